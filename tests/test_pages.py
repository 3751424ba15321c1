"""Large work arrays in mappings of their own (:mod:`cartpos.infra.pages`)."""

from __future__ import annotations

import mmap
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from cartpos.infra.pages import LARGE, mapped_full, mapped_zeros


def test_large_arrays_are_zeroed_private_mappings():
    a = mapped_zeros((LARGE // 8 + 1,))
    assert isinstance(a.base, mmap.mmap) and len(a.base) == a.nbytes
    assert not a.any() and a.flags.writeable and a.flags.c_contiguous
    a[-1] = 3.5
    assert a[-1] == 3.5


def test_small_arrays_are_numpys():
    a = mapped_zeros((4, 5), np.int32)
    assert a.base is None and a.dtype == np.int32 and not a.any()


def test_full_fills_every_entry():
    a = mapped_full((LARGE // 8, 2), np.nan)
    assert a.shape == (LARGE // 8, 2) and np.isnan(a).all()
    b = mapped_full(3, 7.0, np.float32)
    np.testing.assert_array_equal(b, np.full(3, 7.0, np.float32))


def test_compiled_code_sees_the_type_numpy_gives():
    # the engine's kernels are compiled and cached for NumPy's arrays: these must match them
    for shape, dtype in (((LARGE,), np.int32), ((LARGE // 64, 8), np.float64)):
        assert numba.typeof(mapped_zeros(shape, dtype)) == numba.typeof(np.zeros(shape, dtype))


def _vm_flags(address: int) -> str:
    text = Path("/proc/self/smaps").read_text().splitlines()
    inside = False
    for line in text:
        head = line.split()[0] if line else ""
        if "-" in head and all(c in "0123456789abcdef-" for c in head):
            lo, hi = (int(x, 16) for x in head.split("-"))
            inside = lo <= address < hi
        elif inside and line.startswith("VmFlags:"):
            return line
    raise AssertionError(f"no mapping holds {address:#x}")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux's /proc/self/smaps")
def test_no_huge_page_advice_where_numpy_gives_it():
    # NumPy advises MADV_HUGEPAGE ('hg' in VmFlags) on its large allocations; ours carry none
    ours = mapped_zeros(4 * LARGE // 8)
    flags = _vm_flags(ours.ctypes.data).split()
    assert "hg" not in flags
    theirs = np.zeros(4 * LARGE // 8)
    theirs[:] = 1.0
    advises = getattr(np._core.multiarray, "_get_madvise_hugepage", lambda: False)
    if advises():  # the contrast this module exists for
        assert "hg" in _vm_flags(theirs.ctypes.data + theirs.nbytes // 2).split()
