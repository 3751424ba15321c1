"""A study's runs as one tidy table: one row per run, CSV or Parquet, the same columns.

Columns, in order: ``study``, ``arm``, ``stratum``, ``config_id``, ``seed``; every
:class:`~cartpos.learn.train_config.TrainConfig` field except the seed (``voltages`` as a comma
list, V); then every scalar metric of :mod:`cartpos.study.measure`, sorted by name (list-valued
ones, such as ``steady_positions``, and the arrays stay in the store). A metric a run lacks is
empty. Parquet needs pyarrow (``pip install 'cartpos[parquet]'``).

What an export may replace
--------------------------
An export writes a new regular file, or replaces a previous export of cartpos (a CSV whose
header starts with the columns above, or a Parquet file holding them); with ``force``, any
other regular file. It never replaces a folder, a device or other special file (``/dev/null``),
a symbolic link, a SQLite database, the study's store (or its journal files) or the study file
(:func:`check_target`): each is refused with one line before anything is read or written. A
name ending in ``/`` is a folder, so it is refused too (never a file named like the folder).
"""

from __future__ import annotations

import io
import os
import stat
from pathlib import Path

import pandas as pd

from cartpos.errors import ConfigError
from cartpos.infra.io import write_bytes, write_csv
from cartpos.study.results import open_results
from cartpos.study.spec import Study

FORMATS: tuple[str, ...] = ("csv", "parquet")
"""Export formats."""


class MissingExtraError(ConfigError):
    """An optional dependency is not installed."""


EXPORT_HEADER = ("study", "arm", "stratum", "config_id", "seed")
"""The first columns of every export (how a previous export is recognised)."""


def is_export(path: Path, fmt: str) -> bool:
    """Whether the regular file ``path`` is a previous export of cartpos in format ``fmt``."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    if fmt == "csv":
        return head.startswith(",".join(EXPORT_HEADER).encode() + b",")
    if not head.startswith(b"PAR1"):
        return False
    try:
        import pyarrow.parquet as pq

        names = pq.read_schema(path).names
    except Exception:  # not readable as Parquet: not ours
        return False
    return tuple(names[:len(EXPORT_HEADER)]) == EXPORT_HEADER


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def check_target(out: Path | str, fmt: str, study: Study, store_path: Path | str,
                 force: bool = False) -> Path:
    """Check that the export may write ``out`` (see the module docstring); nothing is written.

    Raises
    ------
    ConfigError
        Naming ``--out``, the value and why it is refused.
    """
    text = os.fspath(out)
    if text == "":
        raise ConfigError("--out must not be empty (give the export's file name)")
    if "\0" in text:
        raise ConfigError(f"--out {text!r} contains a NUL byte")
    if text.endswith(("/", os.sep)) or text.endswith(("/.", "/..")) or text in (".", ".."):
        raise ConfigError(f"--out {text!r} names a folder; an export is one file: give its "
                          f"name, such as {os.path.join(text, f'{study.name}.{fmt}')!r}")
    out = Path(text)
    store = Path(store_path)
    protected = [(store, "the study's store")]
    protected += [(store.with_name(store.name + s), "a journal file of the study's store")
                  for s in ("-wal", "-shm", "-journal")]
    if study.source and not study.source.startswith("<"):
        protected.append((Path(study.source), "the study file"))
    for path, what in protected:
        if _same(out, path):
            raise ConfigError(f"--out {text!r} is {what}; an export never replaces it: give "
                              "another file name")
    if os.path.islink(out):
        raise ConfigError(f"--out {text!r} is a symbolic link; give the file itself, or a new "
                          "file name")
    try:
        st = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ConfigError(f"--out {text!r}: cannot check it ({exc.strerror})") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"--out {text!r} is a folder; give a file name")
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"--out {text!r} is not a regular file (a device, FIFO or "
                              "socket); an export never replaces it: give a file name")
        with open(out, "rb") as fh:
            head = fh.read(16)
        if head == b"SQLite format 3\x00":
            raise ConfigError(f"--out {text!r} is a SQLite database (a store?); an export "
                              "never replaces one, not even with --force")
        if not is_export(out, fmt) and not force:
            raise ConfigError(f"--out {text!r} exists and is not a previous cartpos {fmt} "
                              "export; give a new file name, or --force to replace it")
    anchor = Path(os.path.abspath(out)).parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    if not anchor.is_dir():
        raise ConfigError(f"--out {text!r}: {str(anchor)!r} is not a folder")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {text!r}: the folder {str(anchor)!r} is not writable "
                          "(permission denied)")
    return out


def runs_frame(study: Study, store_path: Path | str) -> pd.DataFrame:
    """The tidy table of the study's stored runs (see the module docstring).

    :meth:`cartpos.study.results.StudyResults.frame` of the store.
    """
    return open_results(study, store_path).frame()


def export(study: Study, store_path: Path | str, fmt: str, out: Path | str,
           force: bool = False) -> Path:
    """Write the tidy table as ``fmt`` (``csv`` or ``parquet``) to ``out``, atomically.

    ``out`` must be new or a previous export (or, with ``force``, any regular file): see
    :func:`check_target`.

    Raises
    ------
    MissingExtraError
        For ``parquet`` without pyarrow.
    ConfigError
        If ``out`` may not be written.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; allowed: {', '.join(FORMATS)}")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise MissingExtraError("--format parquet needs pyarrow: pip install "
                                    "'cartpos[parquet]'") from None
    out = check_target(out, fmt, study, store_path, force)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r}: cannot create its folder ({exc.strerror})") \
            from None
    frame = runs_frame(study, store_path)
    if fmt == "csv":
        write_csv(out, frame)
    else:
        buf = io.BytesIO()
        frame.to_parquet(buf, engine="pyarrow", index=False)
        write_bytes(out, buf.getvalue())
    return out
