"""Reusing a report's parts when their inputs did not change (cheap reruns of ``reproduce``).

Each part of ``cartpos reproduce``'s folder (the claims, the figures, the Baselines and Beyond
sections, the study's comparison report) is keyed by the content of its inputs (:func:`part_key`):
a digest of the stored runs it reads (:func:`cells_digest`, :func:`store_digest`), the code that
builds it (:func:`code_key`: the package's source and the libraries that draw and compute) and
its options. The keys, and every file each part wrote with its size and SHA-256, are kept in
:data:`REUSE_MANIFEST` inside the output set. A rerun whose key matches the previous run's,
and whose files in the committed set are intact, hard-links those files into the new set (a
copy where links fail) instead of building the part again.

A missing, damaged or foreign manifest, or a file that changed, only means the part is built
again: reading the manifest never raises.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path, PurePosixPath

from cartpos.infra.io import AREA, committed_files, write_json
from cartpos.infra.version import code_fingerprint

REUSE_MANIFEST = "reuse.json"
"""The manifest of a report folder: each part's key and files."""

FORMAT = 1
"""Version of the manifest's layout; another one is read as no manifest."""

LIBRARIES: tuple[str, ...] = ("numpy", "scipy", "pandas", "matplotlib", "numba")
"""Libraries whose versions are part of :func:`code_key` (they compute and draw the parts)."""


def code_key() -> dict[str, str]:
    """What builds a part: :func:`~cartpos.infra.version.code_fingerprint` and library versions."""
    key = {"cartpos": code_fingerprint()}
    for name in LIBRARIES:
        try:
            key[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            key[name] = "absent"
    return key


def part_key(part: str, **inputs) -> str:
    """SHA-256 (hex) of a part's name, :func:`code_key` and its JSON-ready ``inputs``."""
    text = json.dumps({"part": part, "code": code_key(), "inputs": inputs}, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _feed(digest, data: bytes) -> None:
    digest.update(len(data).to_bytes(8, "little"))
    digest.update(data)


def cells_digest(cells: dict) -> str:
    """SHA-256 (hex) of loaded runs (``config_id -> CellRuns``): seeds, metrics and arrays.

    The cells of :func:`cartpos.study.results.load_cells`, in ``config_id`` order; each run's
    metrics as sorted JSON and each array's dtype, shape and bytes.
    """
    digest = hashlib.sha256()
    for config_id in sorted(cells):
        runs = cells[config_id]
        _feed(digest, config_id.encode("utf-8"))
        _feed(digest, runs.seeds.astype("<i8").tobytes())
        for m in runs.metrics:
            _feed(digest, json.dumps(m, sort_keys=True).encode("utf-8"))
        for name in sorted(runs.arrays):
            _feed(digest, name.encode("utf-8"))
            for a in runs.arrays[name]:
                _feed(digest, f"{a.dtype.str}{a.shape}".encode("ascii"))
                _feed(digest, a.tobytes())
    return digest.hexdigest()


def store_digest(path: Path | str) -> str:
    """SHA-256 (hex) of every run row of the study store ``path``; ``"absent"`` if none is there.

    The rows of :meth:`cartpos.study.store.Store.dump` (config, metrics and arrays as stored),
    so two stores with the same runs have the same digest whatever their page layout. A store
    that cannot be read gives ``"unreadable"`` (the part is then built, and says why).
    """
    from cartpos.errors import CartposError
    from cartpos.study.store import open_reader

    path = Path(path)
    if not path.exists():
        return "absent"
    try:
        reader = open_reader(path)
    except (CartposError, OSError):
        return "unreadable"
    if reader is None:
        return "absent"
    digest = hashlib.sha256()
    try:
        for row in reader.dump():
            for value in row:
                _feed(digest, value if isinstance(value, bytes) else repr(value).encode())
    except (CartposError, OSError):
        return "unreadable"
    finally:
        reader.close()
    return digest.hexdigest()


def file_record(path: Path) -> list:
    """``[size, sha256]`` of one file."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return [path.stat().st_size, digest.hexdigest()]


def _safe(rel: str) -> bool:
    """Whether ``rel`` is a plain relative path inside the folder (no ``..``, not absolute)."""
    p = PurePosixPath(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts and "\\" not in rel


def _checked_parts(raw) -> dict[str, dict]:
    """The well-formed parts of a loaded manifest (the rest dropped)."""
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        return {}
    parts = raw.get("parts")
    if not isinstance(parts, dict):
        return {}
    out = {}
    for name, part in parts.items():
        if not (isinstance(part, dict) and isinstance(part.get("key"), str)
                and isinstance(part.get("files"), dict)):
            continue
        files = part["files"]
        if all(isinstance(k, str) and _safe(k) and isinstance(v, list) and len(v) == 2
               and isinstance(v[0], int) and isinstance(v[1], str) for k, v in files.items()):
            out[name] = part
    return out


def read_manifest(out: Path) -> dict[str, dict]:
    """The parts in ``out``'s committed :data:`REUSE_MANIFEST` (``{}``: missing or damaged)."""
    if REUSE_MANIFEST not in committed_files(out):
        return {}
    try:
        raw = json.loads((out / AREA / "current" / REUSE_MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return _checked_parts(raw)


def _link(src: Path, dst: Path) -> None:
    """Hard-link ``src`` to ``dst`` (a copy where the file system refuses links)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@dataclass
class Reuse:
    """The previous run's parts of a report folder, and the parts this run records.

    Parameters
    ----------
    out : path
        The report folder (its committed set is where reused files come from).
    """

    out: Path
    previous: dict[str, dict] = field(default_factory=dict)
    parts: dict[str, dict] = field(default_factory=dict)
    reused: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.previous = read_manifest(self.out)
        self._committed = set(committed_files(self.out)) if self.previous else set()

    def matches(self, part: str, key: str) -> bool:
        """Whether the previous run built ``part`` with ``key`` and its files are intact."""
        old = self.previous.get(part)
        if old is None or old["key"] != key:
            return False
        current = self.out / AREA / "current"
        for rel, record in old["files"].items():
            if rel not in self._committed:
                return False
            try:
                if file_record(current / rel) != record:
                    return False
            except OSError:
                return False
        return True

    def take(self, part: str, key: str, stage: Path) -> bool:
        """Link ``part``'s previous files into ``stage`` if :meth:`matches`; whether it did.

        Its data (what :meth:`keep` recorded beside the files) is then :meth:`data`.
        """
        if not self.matches(part, key):
            return False
        old = self.previous[part]
        current = self.out / AREA / "current"
        for rel in old["files"]:
            _link(Path(os.path.realpath(current / rel)), Path(stage) / rel)
        self.parts[part] = old
        self.reused.append(part)
        return True

    def data(self, part: str):
        """The JSON-ready data this run's ``part`` carries (kept or taken)."""
        return self.parts[part].get("data")

    def keep(self, part: str, key: str, stage: Path, paths: Iterable[str], data=None) -> None:
        """Record that this run built ``part`` with ``key``, its files and its data.

        ``paths`` are relative to ``stage``; a folder stands for every file below it. ``data``
        is JSON-ready (a section's markdown, the list of figures).
        """
        stage = Path(stage)
        files = {}
        for rel in paths:
            path = stage / rel
            below = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() \
                else [path]
            for p in below:
                files[p.relative_to(stage).as_posix()] = file_record(p)
        self.parts[part] = {"key": key, "files": files, "data": data}

    def write(self, stage: Path) -> None:
        """Write this run's :data:`REUSE_MANIFEST` into ``stage`` (atomically)."""
        write_json(Path(stage) / REUSE_MANIFEST, {"format": FORMAT, "parts": self.parts})
