"""Writing artifacts atomically: JSON, NPZ and CSV, never pickle.

Every writer goes through a temporary file in the destination folder and ``os.replace``, so a
reader never sees half a file. :func:`output_dir` does the same for a group of files: they are
written into a hidden staging folder and moved into place only when all were written.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from cartpos.errors import ConfigError

_UMASK = os.umask(0)
os.umask(_UMASK)


def _clean(obj):
    """Make ``obj`` JSON-ready: numpy scalars and arrays to Python, NaN/inf to ``None``."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def dumps(obj, indent: int | None = 2) -> str:
    """Serialise ``obj`` to deterministic JSON (sorted keys, NaN as ``null``)."""
    return json.dumps(_clean(obj), indent=indent, sort_keys=True, allow_nan=False)


def _atomic_write(path: Path, write) -> Path:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give files the usual mode
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return _atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` atomically."""
    return _atomic_write(path, lambda fh: fh.write(data))


def write_json(path: Path, obj) -> Path:
    """Write ``obj`` as deterministic JSON atomically."""
    return write_text(path, dumps(obj) + "\n")


def write_npz(path: Path, **arrays: np.ndarray) -> Path:
    """Write arrays to an ``.npz`` atomically (load with ``allow_pickle=False``)."""
    for name, a in arrays.items():
        if np.asarray(a).dtype == object:
            raise TypeError(f"array {name!r} has dtype object; refusing to pickle")
    return _atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))


def write_csv(path: Path, frame) -> Path:
    """Write a pandas ``DataFrame`` as CSV atomically (no index, ``%.17g`` floats)."""
    text = frame.to_csv(index=False, float_format="%.17g", lineterminator="\n")
    return write_text(path, text)


def check_writable_dir(out: Path) -> Path:
    """Create ``out`` if needed and check it is a writable folder, else :class:`ConfigError`."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r} is not writable ({exc.strerror})") from None
    return out


@contextlib.contextmanager
def output_dir(out: Path, owned: tuple[str, ...] = ()) -> Iterator[Path]:
    """Stage a group of files and move them into ``out`` only if all were written.

    Yields a hidden staging folder inside ``out``; on normal exit each file and sub-folder in
    it replaces its namesake in ``out``, and any name in ``owned`` that this run did not write
    is removed (so an optional output of an earlier run does not linger as if it were this
    run's); on an exception the staging folder is removed and ``out`` is left as it was.
    """
    out = check_writable_dir(out)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    try:
        for name in owned:
            old = out / name
            if (stage / name).exists() or not old.exists():
                continue
            if old.is_dir() and not old.is_symlink():
                shutil.rmtree(old)
            else:
                old.unlink()
        for item in sorted(stage.iterdir()):
            dest = out / item.name
            if dest.is_dir() and not dest.is_symlink():
                shutil.rmtree(dest)
            os.replace(item, dest)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
