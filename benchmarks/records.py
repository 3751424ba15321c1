"""One record format for every benchmark: the figures, how to reproduce them, and the machine.

A benchmark script builds a :class:`Record` when it starts (which notes the date and the load
average), adds each figure it measured with :meth:`Record.figure` (value, unit, one line on what
it is) and, given ``--json``, writes it with :meth:`Record.write`: atomically, as JSON, to
``benchmarks/records/<name>.json`` (the newest record of a name replaces the older one; git
keeps the history). ``docs/generate.py`` renders every speed, size and time figure of the
README and the docs from these files, and ``tests/test_page_figures.py`` checks that every
such figure on a page is found in a record and that no record is older than the code it
measures.

A record is a JSON object::

    {"name": "compile", "benchmark": "bench_compile.py",
     "command": "python benchmarks/bench_compile.py --repeat 2 --json",
     "commit": "1a2b3c4", "dirty": false, "code": {"src/cartpos/learn": "<git tree hash>"},
     "date": "2026-12-21 08:30 UTC", "cores": 2, "load_start": [1.1, 0.9, 0.8],
     "load_end": [1.3, 1.0, 0.8], "note": "reduced: ...",
     "figures": {"first_train_compile_cpu_s": {"value": 8.6, "unit": "CPU-s",
                                               "what": "compile CPU-s of a first train"}},
     "data": {...}}

``code`` maps each measured path (the modules the figures depend on, and the script) to its git
object hash at the commit measured; a record is *stale* when one of these differs from the
same path's hash at ``HEAD`` (:func:`stale`): the code it measures changed after it was made.
Content, not ancestry, decides, so a rebase that leaves the measured code alone keeps its
records fresh. Run the scripts from a clean checkout: a record of uncommitted code says
``"dirty": true`` and counts as stale.

Use it from a script in this folder as ``import records`` (the script's folder is first on
``sys.path``); ``docs/generate.py`` and the tests import it by its path.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from cartpos.errors import CartposError

ROOT = Path(__file__).resolve().parents[1]
"""The checkout this file is in."""

RECORDS = ROOT / "benchmarks" / "records"
"""Where the records live, one ``<name>.json`` each."""

UNITS = ("s", "CPU-s", "ms", "ns", "MiB", "MB", "GB", "runs/s", "steps/s", "M steps/s",
         "M steps/CPU-s", "M agent-steps/s", "x", "count", "%")
"""The units a figure may have (a figure with another unit is refused)."""


class RecordError(CartposError):
    """A record that cannot be made or read; the message names the bad value."""


def _git(*args: str, root: Path = ROOT) -> str | None:
    """``git args`` in ``root``; its stripped stdout, or None without git or a repository."""
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                             timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def code_hashes(paths: tuple[str, ...], rev: str = "HEAD", root: Path = ROOT
                ) -> dict[str, str] | None:
    """Each path's git object hash (a tree for a folder, a blob for a file) at ``rev``.

    Returns None when git or the repository is unavailable; a path git does not know at
    ``rev`` maps to ``""``.
    """
    if _git("rev-parse", "--git-dir", root=root) is None:
        return None
    return {p: _git("rev-parse", f"{rev}:{p}", root=root) or "" for p in paths}


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages, two decimals."""
    return [round(x, 2) for x in os.getloadavg()]


def _command() -> str:
    """The command line that ran this process, with the script's path relative to the checkout."""
    script = Path(sys.argv[0]).resolve()
    shown = script.relative_to(ROOT) if script.is_relative_to(ROOT) else Path(script.name)
    return shlex.join(["python", str(shown), *sys.argv[1:]])


@dataclass
class Record:
    """A benchmark's record in the making: make it at the start, write it at the end.

    Parameters
    ----------
    name : str
        The record's name: its file is ``benchmarks/records/<name>.json``.
    measures : tuple of str
        The paths (relative to the checkout) of the code the figures depend on; the script
        itself is added. A change to any of them makes the record stale.
    note : str, optional
        What a reader must know (a reduced size, a loaded machine), quoted with the figures.
    command : str, optional
        The command that reproduces the figures (default: this process's command line).
    """

    name: str
    measures: tuple[str, ...]
    note: str | None = None
    command: str | None = None
    figures: dict[str, dict] = field(default_factory=dict)
    date: str = field(default_factory=lambda: dt.datetime.now(dt.UTC)
                      .strftime("%Y-%m-%d %H:%M UTC"))
    load_start: list[float] = field(default_factory=load_average)

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise RecordError(f"record name {self.name!r} is not a plain file name")
        if self.command is None:
            self.command = _command()
        script = Path(sys.argv[0]).resolve()
        if script.is_relative_to(ROOT) and script.suffix == ".py":
            own = str(script.relative_to(ROOT))
            if own not in self.measures:
                self.measures = (*self.measures, own)
        # the code measured is the code at the start (HEAD may move while a benchmark runs)
        self._code = code_hashes(self.measures)
        self._dirty = (None if self._code is None else
                       bool(_git("status", "--porcelain", "--", *self.measures)))
        self._commit = _git("rev-parse", "--short", "HEAD")

    def figure(self, key: str, value: float, unit: str, what: str) -> None:
        """Add a figure: ``value`` in ``unit`` (one of :data:`UNITS`); ``what`` says what it is."""
        if unit not in UNITS:
            raise RecordError(f"figure {key!r}: unit {unit!r} is not one of {', '.join(UNITS)}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise RecordError(f"figure {key!r}: value {value!r} is not finite")
        self.figures[key] = {"value": value, "unit": unit, "what": what}

    def as_dict(self, data: dict | None = None) -> dict:
        """The record as written: the code and load at the start, the load at the end now."""
        return {"name": self.name, "benchmark": Path(sys.argv[0]).name,
                "command": self.command, "commit": self._commit,
                "dirty": self._dirty, "code": self._code, "date": self.date,
                "cores": len(os.sched_getaffinity(0)), "load_start": self.load_start,
                "load_end": load_average(), "note": self.note, "figures": self.figures,
                "data": data if data is not None else {}}

    def write(self, path: Path | str | None = None, data: dict | None = None) -> Path:
        """Write the record atomically (default ``benchmarks/records/<name>.json``); its path.

        ``data``: the benchmark's full measurements (rows, repeats), kept beside the figures.
        """
        from cartpos.infra.io import write_json

        if not self.figures:
            raise RecordError(f"record {self.name!r} has no figure to write")
        target = Path(path) if path is not None else RECORDS / f"{self.name}.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        return write_json(target, self.as_dict(data))


def add_json_option(parser: argparse.ArgumentParser, name: str) -> None:
    """``--json [PATH]``: write the record (default ``benchmarks/records/<name>.json``);
    ``--note TEXT``: what its reader must know (a reduced size, say), kept in the record."""
    default = RECORDS / f"{name}.json"
    parser.add_argument("--json", nargs="?", const=str(default), default=None, metavar="PATH",
                        help=f"write the benchmark record (default: "
                             f"benchmarks/records/{name}.json)")
    parser.add_argument("--note", default=None,
                        help="what a reader of the record must know (e.g. a reduced size)")


def read(path: Path | str) -> dict:
    """One record from its file; :class:`RecordError` when it is not a record."""
    path = Path(path)
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RecordError(f"{path.name}: not a readable JSON record ({exc})") from None
    missing = [k for k in ("name", "command", "date", "cores", "load_start", "load_end",
                           "figures") if k not in rec]
    if missing:
        raise RecordError(f"{path.name}: record lacks {', '.join(missing)}")
    return rec


def load(name: str, folder: Path = RECORDS) -> dict:
    """The record ``name`` (``benchmarks/records/<name>.json``)."""
    path = Path(folder) / f"{name}.json"
    if not path.exists():
        raise RecordError(f"no benchmark record {name!r} (run its benchmark with --json)")
    return read(path)


def all_records(folder: Path = RECORDS) -> dict[str, dict]:
    """Every record in ``folder``: name -> record."""
    return {p.stem: read(p) for p in sorted(Path(folder).glob("*.json"))}


def stale(rec: dict, root: Path = ROOT) -> str | None:
    """Why ``rec`` is older than the code it measures, or None (fresh, or git unavailable).

    Stale means: the record measured uncommitted code (``dirty``), or a measured path's git
    object hash at ``HEAD`` differs from the one recorded.
    """
    if rec.get("code") is None:
        return "the record names no measured code (made without git)"
    now = code_hashes(tuple(rec["code"]), root=root)
    if now is None:
        return None
    if rec.get("dirty"):
        return f"measured uncommitted changes at {rec.get('commit')}"
    changed = [p for p, h in rec["code"].items() if now.get(p) != h]
    if changed:
        return f"{', '.join(changed)} changed since {rec.get('commit')}"
    return None


def load_words(rec: dict) -> str:
    """``"load 1.1 at the start, 1.3 at the end"``: the 1-minute load averages of a record."""
    return (f"load {rec['load_start'][0]:.2g} at the start, {rec['load_end'][0]:.2g} "
            "at the end")



def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/records.py``: each record, its date and load, fresh or stale, and
    the command that remakes it; exit 1 when one is stale (so a script can rerun those)."""
    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("--stale", action="store_true", help="print only the stale records' commands")
    args = ap.parse_args(argv)
    any_stale = False
    for name, rec in all_records().items():
        why = stale(rec)
        any_stale |= why is not None
        if args.stale:
            if why is not None:
                print(rec["command"])
            continue
        print(f"{name}: {rec['date']}, {load_words(rec)}: "
              f"{'fresh' if why is None else 'STALE (' + why + ')'}\n    {rec['command']}")
    return 1 if any_stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
