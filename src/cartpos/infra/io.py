"""Writing artifacts atomically: JSON, NPZ and CSV, never pickle; output folders as one set.

Every writer goes through a temporary file in the destination folder and ``os.replace``, so a
reader never sees half a file. :func:`output_dir` does the same for a *group* of files: a
command's outputs appear together or not at all, and a reader never sees some files of one
run beside files of another.

Layout of an output folder
--------------------------
::

    out/
      .cartpos/                  cartpos's own area
        current -> v-k3j9x2ab    the committed set (a symlink, switched by ONE os.replace)
        v-k3j9x2ab/              the committed files, and .manifest.json naming them
      report.md -> .cartpos/current/report.md
      figures   -> .cartpos/current/figures
      notes.txt                  a file of the user's: never touched

Each name a command writes appears in ``out`` as a relative symlink through
``.cartpos/current``. A commit stages the new files in ``.cartpos/.staging-*``, renames the
staging folder to a new version, makes sure each of its names has its symlink, and then
replaces the ``current`` symlink: that one ``os.replace`` switches every name at once from the
old set to the new one. Names of the old set that the new one lacks stop resolving at that
moment (their dangling symlinks are removed right after), so one run's ``run.json`` never
sits beside another run's ``runs.json``. Then the old version is deleted.

Files of the user's are kept: anything in ``out`` that is not one of cartpos's symlinks is left
alone, and files the user put inside a folder cartpos wrote (``figures/``, ``beyond/``) are
carried (hard-linked) into the new version before the switch. A file cartpos did not write
is never replaced: when the new set holds a name that, in ``out``, is a file of the user's
(``report.md`` the user wrote, a file of a cartpos version before this layout, a file the user
put at ``figures/1.png``), the commit is refused with one line naming it, before anything
changes (:class:`OutputConflictError`); with ``force`` such a file is replaced (set aside,
then removed after the switch). A command that knows the names it writes says so to
:func:`claim_output`, which refuses the same before the work starts.

A folder is locked (:func:`cartpos.infra.locks.lock_folder`) from :func:`claim_output` (before a
command starts its work) to the end of the commit, so a second writer is refused with one line.
A run that dies (``SIGKILL``, power loss of the process) leaves at most a staging folder, a
half version or ``*.tmp`` files; the next claim of the folder removes them. A failed run that
created ``out`` removes it again (one killed outright can leave it behind, empty, for the next
run to reuse). Process death is covered; surviving a machine crash would also need ``fsync``
calls, which these writers do not make. A reader that lists a folder while a commit deletes
the previous version can see a name vanish under it, as with any replaced file; files it has
opened stay readable.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from cartpos.errors import ConfigError
from cartpos.infra.locks import lock_folder

_UMASK = os.umask(0)
os.umask(_UMASK)

AREA = ".cartpos"
"""Name of cartpos's own sub-folder of an output folder."""

CURRENT = "current"
"""Name of the symlink, inside :data:`AREA`, naming the committed version."""

MANIFEST = ".manifest.json"
"""File, inside each version, listing the paths the run wrote (the rest is the user's)."""

INNER_PATH_RESERVE = 200
"""Bytes of path kept free below ``--out`` for the names cartpos creates inside it."""

class OutputConflictError(ConfigError):
    """``--out`` holds a file of the user's where this command would write one of its own."""


_TMP_FILE = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
"""Names of this module's temporary files (``.NAME.XXXXXXXX.tmp``)."""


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


# ---------------------------------------------------------------------- single files
@contextlib.contextmanager
def atomic_file(path: Path | str) -> Iterator:
    """Open a temporary binary file beside ``path``; on success it replaces ``path``.

    Lets a writer stream a large file (chunk by chunk) and still publish it in one step; on
    an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give files the usual mode
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _atomic_write(path: Path, write) -> Path:
    with atomic_file(path) as fh:
        write(fh)
    return Path(path)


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


def csv_text(frame, header: bool = True) -> str:
    """A pandas ``DataFrame`` as CSV text (no index, ``%.17g`` floats, LF line ends)."""
    return frame.to_csv(index=False, header=header, float_format="%.17g", lineterminator="\n")


def columns_csv_text(columns: dict, header: bool = True) -> str:
    """Numeric columns as CSV text, the bytes :func:`csv_text` gives for their ``DataFrame``.

    For the large numeric tables (learning curves, rollouts), without building a frame:
    integer columns as decimal integers, float columns as ``%.17g`` with NaN as an empty cell.

    Parameters
    ----------
    columns : dict of str to array_like
        Equal-length 1-D integer or float arrays, in column order.
    header : bool
        Start with the line of column names.
    """
    import numpy as np

    arrays = [np.asarray(values) for values in columns.values()]
    formats = []
    for a in arrays:
        if a.dtype.kind not in "iuf":
            raise TypeError(f"columns_csv_text takes integer or float columns, got {a.dtype}")
        formats.append("%d" if a.dtype.kind in "iu" else "%.17g")
    sizes = {a.size for a in arrays}
    if len(sizes) > 1:
        raise ValueError(f"columns_csv_text takes equal-length columns, got lengths "
                         f"{sorted(sizes)}")
    n = sizes.pop() if sizes else 0
    head = ",".join(columns) + "\n" if header else ""
    if n == 0:
        return head
    cells = np.empty((n, len(arrays)), dtype=object)  # row-major: the cells in file order
    for j, a in enumerate(arrays):
        cells[:, j] = a.tolist()
    # one formatting call for the whole table; a float NaN prints "nan", the only cell that
    # can, and becomes an empty cell
    body = (",".join(formats) + "\n") * n % tuple(cells.ravel().tolist())
    return head + body.replace("nan", "")


def write_csv(path: Path, frame) -> Path:
    """Write a pandas ``DataFrame`` as CSV atomically (no index, ``%.17g`` floats)."""
    return write_text(path, csv_text(frame))


def write_csv_chunks(path: Path, frames: Iterable) -> Path:
    """Write an iterable of ``DataFrame`` chunks as one CSV atomically (header once).

    Only one chunk is held at a time, so the file may be far larger than memory. The bytes are
    those of :func:`write_csv` on the concatenated frame.
    """
    with atomic_file(path) as fh:
        for i, frame in enumerate(frames):
            fh.write(csv_text(frame, header=i == 0).encode("utf-8"))
    return Path(path)


# ---------------------------------------------------------------------- checking --out
def _short(text: str, keep: int = 24) -> str:
    return text if len(text) <= 2 * keep + 3 else f"{text[:keep]}...{text[-keep:]}"


def _nearest_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path("/")  # pragma: no cover - "/" always exists


def check_out_path(out: Path | str, option: str = "--out") -> Path:
    """Check that ``out`` can be an output folder, without creating or writing anything.

    Checks the name (not empty, no NUL byte, each part within the file system's ``NAME_MAX``,
    the whole within ``PATH_MAX`` with :data:`INNER_PATH_RESERVE` bytes to spare), that it
    is a folder if it exists, and that the nearest existing folder above it is writable.

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    ConfigError
        Naming ``option`` and the value.
    """
    text = os.fspath(out)
    if text == "":
        raise ConfigError(f"{option} must not be empty")
    if "\0" in text:
        raise ConfigError(f"{option} {text!r} contains a NUL byte")
    path = Path(text)
    absolute = Path(os.path.abspath(text))
    anchor = _nearest_existing(absolute)
    probe = anchor if anchor.is_dir() else anchor.parent
    try:
        name_max = os.pathconf(probe, "PC_NAME_MAX")
        path_max = os.pathconf(probe, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for part in absolute.parts:
        n = len(os.fsencode(part))
        if n > name_max:
            raise ConfigError(
                f"{option} {_short(text)!r} has a name of {n} bytes ({_short(part, 10)!r}); "
                f"the file system allows at most {name_max}"
            )
    n = len(os.fsencode(str(absolute)))
    if n + INNER_PATH_RESERVE > path_max:
        raise ConfigError(
            f"{option} {_short(text)!r} is {n} bytes long; with the {INNER_PATH_RESERVE} "
            f"bytes cartpos needs below it that passes the file system's limit of {path_max}"
        )
    if anchor == absolute:
        if not path.is_dir():
            raise ConfigError(f"{option} {text!r} exists and is not a folder")
        anchor_dir = absolute
    else:
        if not anchor.is_dir():
            raise ConfigError(f"{option} {text!r}: {str(anchor)!r} is not a folder")
        anchor_dir = anchor
    reason = None
    if not os.access(anchor_dir, os.W_OK | os.X_OK):
        reason = "permission denied"
    else:
        with contextlib.suppress(OSError):
            if os.statvfs(anchor_dir).f_flag & os.ST_RDONLY:
                reason = "read-only file system"
    if reason:
        raise ConfigError(f"{option} {text!r} is not writable ({reason})")
    return path


def check_writable_dir(out: Path) -> Path:
    """Create ``out`` if needed and check it is a writable folder, else :class:`ConfigError`.

    For a check without side effects (before a command's work starts) use
    :func:`check_out_path`; :func:`claim_output` creates the folder and removes it again if
    the run fails.
    """
    out = check_out_path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r} is not writable ({exc.strerror})") from None
    return out


# ---------------------------------------------------------------------- claiming a folder
_CLAIMED: dict[tuple[int, int], list] = {}
"""Output folders this process has claimed, by ``(st_dev, st_ino)``: ``[depth, force]``."""


def _make_dirs(out: Path) -> list[Path]:
    """Create ``out`` and missing parents; return the folders created, outermost first."""
    missing = []
    p = Path(os.path.abspath(out))
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    created = []
    try:
        for d in reversed(missing):
            try:
                os.mkdir(d)
            except FileExistsError:
                if not os.path.isdir(d):
                    raise
                continue  # another process made it meanwhile: it is not ours to remove
            created.append(d)
    except OSError as exc:
        _remove_created(out, created)
        raise ConfigError(f"--out {str(out)!r} is not writable ({exc.strerror})") from None
    return created


def _remove_created(out: Path, created: list[Path]) -> None:
    """Undo :func:`_make_dirs` after a failed run: only folders that hold nothing of value."""
    area = Path(out) / AREA
    if not os.path.lexists(area / CURRENT):
        shutil.rmtree(area, ignore_errors=True)
    for d in reversed(created):
        try:
            os.rmdir(d)
        except OSError:
            break


def _is_our_link(entry: Path) -> bool:
    """Whether ``entry`` (in an output folder) is one of cartpos's name symlinks."""
    try:
        return os.readlink(entry) == f"{AREA}/{CURRENT}/{entry.name}"
    except OSError:
        return False


def _current_version(area: Path) -> Path | None:
    try:
        target = os.readlink(area / CURRENT)
    except OSError:
        return None
    version = area / target
    return version if "/" not in target and version.is_dir() else None


def _recover(out: Path) -> None:
    """Remove what dead runs left in ``out``: staging, half versions, temporaries, dead links.

    Entries a dead commit had set aside (``.aside-TOKEN``) go back to their place unless that
    commit's switch happened (its version is current), in which case they were superseded.
    """
    area = out / AREA
    keep = _current_version(area)
    if os.path.lexists(area):
        for entry in sorted(area.iterdir()):
            token = entry.name.removeprefix(".aside-")
            if entry.name.startswith(".aside-") and (keep is None or keep.name != f"v-{token}"):
                _restore_aside(out, entry)
        if keep is None:
            shutil.rmtree(area, ignore_errors=True)
        else:
            for entry in area.iterdir():
                if entry.name != CURRENT and entry != keep:
                    _remove(entry)
    for entry in out.iterdir():
        name = entry.name
        if name.startswith(".staging-") and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)  # left by cartpos before this layout
        elif _TMP_FILE.match(name) and entry.is_file() and not entry.is_symlink():
            _remove(entry)
        elif _is_our_link(entry) and not entry.exists():
            _remove(entry)


def _restore_aside(out: Path, aside: Path) -> None:
    """Put the entries a failed commit set aside back where they were."""
    for entry in sorted(aside.iterdir()):
        dest = out / entry.name
        if _is_our_link(dest):
            os.unlink(dest)
        if not os.path.lexists(dest):
            os.rename(entry, dest)
    with contextlib.suppress(OSError):
        aside.rmdir()


def _remove(path: Path) -> None:
    """Remove a file, symlink or folder tree; best effort."""
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.unlink(path)
    except FileNotFoundError:
        pass


def _real_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink()


def _replaced(root: Path, stage: Path, ours: set[str], rel: str = "") -> list[str]:
    """Entries below ``root`` that the staged set would replace and cartpos did not write.

    ``root`` is a folder whose paths, prefixed with ``rel``, are paths of the set (the old
    version, or a real folder in ``out``); ``ours`` the paths of it cartpos wrote.
    """
    found = []
    for entry in sorted(root.iterdir()):
        path = f"{rel}{entry.name}"
        if not rel and entry.name == MANIFEST:
            continue
        target = stage / path
        if not os.path.lexists(target):
            continue
        if _real_dir(entry) and _real_dir(target):
            found += _replaced(entry, stage, ours, f"{path}/")
        elif path not in ours:
            found.append(path)
    return found


def _refuse_conflicts(out: Path, found: list[str]) -> None:
    if not found:
        return
    shown = ", ".join(repr(p) for p in found[:3]) + (f" and {len(found) - 3} more"
                                                      if len(found) > 3 else "")
    raise OutputConflictError(
        f"--out {str(out)!r} holds {shown}, which cartpos did not write; it never replaces a "
        "file of yours: move it, give another --out, or --force to replace it")


def check_names(out: Path | str, names: Iterable[str]) -> None:
    """Refuse ``out`` if a top-level name the command writes is a file of the user's.

    The check :func:`claim_output` makes before the work (``names``: the files and folders
    the command will write at the top of ``out``; a real folder of such a name is fine, what
    is inside it is checked at the commit).

    Raises
    ------
    OutputConflictError
        Naming the files.
    """
    out = Path(out)
    found = []
    for name in names:
        entry = out / name
        if os.path.lexists(entry) and not _is_our_link(entry) and not _real_dir(entry):
            found.append(name)
    _refuse_conflicts(out, found)


def conflicts(out: Path, stage: Path) -> list[str]:
    """Paths of ``out`` that committing ``stage`` would replace and cartpos did not write.

    A top-level entry that is not cartpos's symlink, a file the user put inside one of
    cartpos's folders, a file inside a real folder of a name the set writes: each whose path
    the staged set also holds (a folder beside a folder is merged, not replaced).
    """
    old = _current_version(out / AREA)
    found = [] if old is None else _replaced(old, stage, _read_manifest(old))
    for entry in sorted(stage.iterdir()):
        name = entry.name
        mine = out / name
        if not os.path.lexists(mine) or _is_our_link(mine):
            continue
        if _real_dir(mine) and _real_dir(entry):
            found += _replaced(mine, stage, set(), f"{name}/")
        else:
            found.append(name)
    return sorted(set(found))


@contextlib.contextmanager
def claim_output(out: Path | str, names: Iterable[str] = (),
                 force: bool = False) -> Iterator[Path]:
    """Claim ``out`` as this command's output folder for the ``with`` block.

    Checks the path (:func:`check_out_path`), creates the folder if needed, locks it against
    other writers (:func:`cartpos.infra.locks.lock_folder`) and removes what dead runs left there.
    If the block fails and this claim created the folder, the folder is removed again (unless
    it holds a committed set or files of the user's). Call it before a command's work starts,
    so that a busy folder is refused at once; :func:`output_dir` inside it reuses the claim.
    Nested claims of the same folder in one process just enter.

    Parameters
    ----------
    out : path
    names : iterable of str
        The names the command writes at the top of ``out``: one that is a file of the user's
        is refused now (:func:`check_names`), before the work, unless ``force``.
    force : bool
        Let the commits inside the claim replace files cartpos did not write.

    Raises
    ------
    ConfigError
        If ``out`` cannot be a writable folder.
    OutputConflictError
        If a name of ``names`` is a file of the user's (and not ``force``).
    cartpos.infra.locks.BusyError
        If another process holds the folder.
    """
    out = check_out_path(out)
    if not force:
        check_names(out, names)
    created = _make_dirs(out)
    try:
        st = os.stat(out)
    except OSError as exc:  # removed by another process since: nothing here is ours
        raise ConfigError(f"--out {str(out)!r} is not writable ({exc.strerror})") from None
    key = (st.st_dev, st.st_ino)
    if key in _CLAIMED:
        _CLAIMED[key][0] += 1
        saved = _CLAIMED[key][1]
        _CLAIMED[key][1] = saved or force
        try:
            yield out
        finally:
            _CLAIMED[key][0] -= 1
            _CLAIMED[key][1] = saved
        return
    # A folder this claim created is removed on failure only while the lock is held: if the
    # lock is refused, another process made the folder its own and it is left alone.
    with lock_folder(out):
        _CLAIMED[key] = [1, force]
        try:
            _recover(out)
            yield out
        except BaseException:
            if created:
                _remove_created(out, created)
            raise
        finally:
            del _CLAIMED[key]


# ---------------------------------------------------------------------- committing a set
def _walk(root: Path) -> list[str]:
    """Every path below ``root`` (files, folders, symlinks), relative, in sorted order."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        for name in sorted(dirnames + filenames):
            found.append((rel / name).as_posix())
    return sorted(found)


def _read_manifest(version: Path) -> set[str]:
    try:
        return set(json.loads((version / MANIFEST).read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError):
        return set()


def _link_tree(src: Path, dst: Path) -> None:
    """Put ``src`` (file, symlink or folder) at ``dst`` by hard links, copying if need be."""
    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
    elif src.is_dir():
        os.mkdir(dst)
        for child in sorted(src.iterdir()):
            _link_tree(child, dst / child.name)
    else:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def _carry(old: Path, new: Path, ours: set[str], rel: str = "") -> None:
    """Carry the user's entries of folder ``old`` into ``new`` (this run's files win).

    ``ours`` holds the paths (relative to the version root) cartpos wrote into ``old``; every
    other entry is the user's. Folders of cartpos's are searched for user entries inside.
    """
    for entry in sorted(old.iterdir()):
        path = f"{rel}{entry.name}"
        if not rel and entry.name == MANIFEST:
            continue
        target = new / entry.name
        is_dir = entry.is_dir() and not entry.is_symlink()
        if path in ours and not is_dir:
            continue  # an old output of cartpos's: superseded
        if is_dir and (path in ours or os.path.lexists(target)):
            if os.path.lexists(target) and not (target.is_dir() and not target.is_symlink()):
                continue  # this run wrote a file where the old set had a folder
            made = not os.path.lexists(target)
            if made:
                os.mkdir(target)
            _carry(entry, target, ours, f"{path}/")
            if made and not any(target.iterdir()):
                os.rmdir(target)  # a folder of cartpos's with nothing of the user's in it
        elif not os.path.lexists(target):
            _link_tree(entry, target)


def _ensure_link(out: Path, name: str, aside: Path) -> None:
    """Make ``out/name`` cartpos's symlink through ``current`` (before the switch).

    An entry of that name that is not cartpos's symlink (a file or folder from before this
    layout) is first moved into ``aside``, from where a failed commit puts it back.
    """
    entry = out / name
    if _is_our_link(entry):
        return
    tmp = out / AREA / f".link-{name}"
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    os.symlink(f"{AREA}/{CURRENT}/{name}", tmp)
    if os.path.lexists(entry):
        aside.mkdir(exist_ok=True)
        os.rename(entry, aside / name)
    os.replace(tmp, entry)


def _claimed_force(out: Path) -> bool:
    with contextlib.suppress(OSError):
        st = os.stat(out)
        return bool(_CLAIMED.get((st.st_dev, st.st_ino), [0, False])[1])
    return False


def _commit(out: Path, stage: Path, force: bool = False) -> None:
    """Publish ``stage`` as the committed set of ``out`` (see the module docstring).

    Refused (:class:`OutputConflictError`, nothing changed) when it would replace a file
    cartpos did not write (:func:`conflicts`), unless ``force``.
    """
    if not force:
        _refuse_conflicts(out, conflicts(out, stage))
    area = out / AREA
    old = _current_version(area)
    ours = _read_manifest(old) if old is not None else set()
    written = _walk(stage)
    token = stage.name.removeprefix(".staging-")
    aside = area / f".aside-{token}"
    if old is not None:
        _carry(old, stage, ours)
    names = sorted(p.name for p in stage.iterdir())
    for name in names:  # user files inside a real folder of a name we now write
        entry = out / name
        if entry.is_dir() and not entry.is_symlink() and (stage / name).is_dir():
            _carry(entry, stage / name, set(), f"{name}/")
    write_json(stage / MANIFEST, written)
    version = area / f"v-{token}"
    os.rename(stage, version)
    try:
        for name in names:
            _ensure_link(out, name, aside)
        pointer = area / f".current-{token}"
        os.symlink(version.name, pointer)
        os.replace(pointer, area / CURRENT)  # THE switch: every name now shows the new set
    except BaseException:
        with contextlib.suppress(OSError):  # undo; what is left, the next claim removes
            for name in names:
                if _is_our_link(out / name) and not (out / name).exists():
                    os.unlink(out / name)
            if os.path.lexists(aside):
                _restore_aside(out, aside)
            _remove(version)
        raise
    try:
        for entry in out.iterdir():
            if _is_our_link(entry) and entry.name not in names:
                os.unlink(entry)
        for entry in area.iterdir():
            if entry.name != CURRENT and entry != version:
                _remove(entry)
    except OSError:  # pragma: no cover - tidying only; the next claim of the folder finishes it
        pass


@contextlib.contextmanager
def output_dir(out: Path, owned: tuple[str, ...] = (), force: bool = False) -> Iterator[Path]:
    """Stage a group of files and publish them in ``out`` as one set, or not at all.

    Yields a staging folder (inside ``out/.cartpos``) to write the files and sub-folders into.
    On normal exit the staged set replaces the folder's previous set in one atomic step (see
    the module docstring); names of the previous set that this run did not write are gone
    from then on, and the user's own files are kept. On an exception the staging folder is
    removed and ``out`` is left as it was (a folder this claim created is removed).

    Parameters
    ----------
    out : path
        The output folder (created if needed; claimed and locked for the block, see
        :func:`claim_output`).
    owned : tuple of str
        Kept for callers that list the names they may write; every commit replaces the whole
        previous set, so no name needs listing for its old copy to go.
    force : bool
        Replace files cartpos did not write (see the module docstring); also on when the
        claim this block is nested in was made with ``force``.

    Raises
    ------
    OutputConflictError
        If the set would replace a file cartpos did not write (and not ``force``): nothing
        in ``out`` changed.
    """
    del owned  # every name of the previous set is replaced or dropped by the commit
    with claim_output(out, force=force) as out:
        area = out / AREA
        try:
            area.mkdir(exist_ok=True)
            stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=area))
            os.chmod(stage, 0o777 & ~_UMASK)  # mkdtemp makes 0700; readers need the usual mode
        except OSError as exc:
            raise ConfigError(f"--out {str(out)!r} is not writable ({exc.strerror})") from None
        try:
            yield stage
            _commit(out, stage, force or _claimed_force(out))
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            if _current_version(area) is None:
                shutil.rmtree(area, ignore_errors=True)
            raise


def committed_files(out: Path | str) -> list[str]:
    """The paths (relative, sorted) of the committed set of ``out`` that cartpos wrote."""
    version = _current_version(Path(out) / AREA)
    return [] if version is None else sorted(_read_manifest(version))


__all__ = [
    "AREA",
    "OutputConflictError",
    "atomic_file",
    "check_names",
    "check_out_path",
    "check_writable_dir",
    "claim_output",
    "committed_files",
    "conflicts",
    "csv_text",
    "dumps",
    "output_dir",
    "write_bytes",
    "write_csv",
    "write_csv_chunks",
    "write_json",
    "write_npz",
    "write_text",
]

