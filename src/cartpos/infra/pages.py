"""Large work arrays in anonymous mappings of their own, without NumPy's huge-page advice.

On Linux NumPy advises the kernel (``madvise(MADV_HUGEPAGE)``) to back every allocation of
4 MiB or more with transparent huge pages. Where the kernel's huge-page ``defrag`` setting is
``madvise`` (a common default), a first touch of such memory while no huge page is free makes
the kernel reclaim and compact memory synchronously instead of falling back to small pages
(NumPy's own issue tracker describes it; the variable ``NUMPY_MADVISE_HUGEPAGE=0`` turns the
advice off for a whole process). The engine allocates its outputs afresh on every call (for
2000 runs of the paper's protocol, 72 MB of round totals and lengths) and writes them once,
in order, so huge pages buy it little and such stalls can cost it a large share of a call:
on the machine of ``benchmarks/train_gap.json`` they were most of its system time.

:func:`mapped_zeros` and :func:`mapped_full` therefore give arrays of :data:`LARGE` bytes or
more their own private anonymous mapping (``mmap``), zero-filled by the kernel, under the
system's own huge-page policy and without the advice; smaller arrays, and systems without
anonymous mappings, get NumPy's. The memory is returned when the last view of the array is gone.
"""

from __future__ import annotations

import math
import mmap

import numpy as np

LARGE = 4 << 20
"""Bytes from which NumPy gives its huge-page advice and :func:`mapped_zeros` a mapping (4 MiB)."""

_FLAGS = getattr(mmap, "MAP_PRIVATE", None), getattr(mmap, "MAP_ANONYMOUS", None)


def mapped_zeros(shape: int | tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """``numpy.zeros(shape, dtype)``, in a private anonymous mapping when it is large.

    Examples
    --------
    >>> a = mapped_zeros((1024, 1024), np.int32)
    >>> a.shape, a.dtype.name, int(a.sum()), a.flags.writeable
    ((1024, 1024), 'int32', 0, True)
    """
    dtype = np.dtype(dtype)
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    nbytes = math.prod(shape) * dtype.itemsize
    private, anonymous = _FLAGS
    if nbytes < LARGE or private is None or anonymous is None:
        return np.zeros(shape, dtype)
    buf = mmap.mmap(-1, nbytes, flags=private | anonymous)
    return np.ndarray(shape, dtype, buffer=buf)


def mapped_full(shape: int | tuple[int, ...], value: float, dtype=np.float64) -> np.ndarray:
    """``numpy.full(shape, value, dtype)``, in a private anonymous mapping when it is large."""
    out = mapped_zeros(shape, dtype)
    out.fill(value)
    return out
