"""Bytes per run in a study store, part by part, for the paper's protocol.

Run ``python benchmarks/store_bytes.py [--runs N] [--json PATH]``: trains seeds ``0 .. N-1`` of
the paper's study (``studies/paper.toml``: R1-R3 under paper-code, euler and exact, one eval
cart, the paper's protocol) into a fresh store with ``cartpos study run``, then measures

* the file's size per run (every page: rows, the ``(cell, seed)`` index, the ``cells`` and
  ``meta`` tables, free space), after the journal is folded in;
* SQLite's pages per table and index (``dbstat``), per run;
* each run's ``data`` blob (compressed) and, inside it, the bytes of each part before
  compression (the metrics JSON and each array of :data:`cartpos.study.store.ARRAYS`).

``--store PATH`` measures an existing store instead (say, the ``paper.sqlite`` of ``cartpos
reproduce``). The record (JSON) carries the value, its unit, the command, the commit, the
date, the cores and the load at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import subprocess
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                    os.environ.get("PYTHONPATH", "")]),
       "MPLBACKEND": "Agg"}


def breakdown(store: Path) -> dict:
    """What the store at ``store`` spends per run: the file, its pages, the parts of a row."""
    sys.path.insert(0, str(ROOT / "src"))
    from cartpos.study.store import ARRAYS, SCHEMA_VERSION, open_reader, unpack_data

    con = sqlite3.connect(store)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    n = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    pages = dict(con.execute("SELECT name, SUM(pgsize) FROM dbstat GROUP BY name"))
    cells = con.execute("SELECT COUNT(*) FROM cells").fetchone()[0]
    zdicts = dict(con.execute("SELECT cell, zdict FROM cells"))
    data = raw_metrics = 0
    raw = dict.fromkeys(ARRAYS, 0)
    for cell, blob in con.execute("SELECT cell, data FROM runs"):
        data += len(blob)
        metrics, arrays = unpack_data(blob, zdicts[cell])
        raw_metrics += len(metrics.encode("utf-8"))
        for name, part in zip(ARRAYS, arrays, strict=True):
            raw[name] += len(part)
    con.close()
    reader = open_reader(store)  # the store reads back: a sound file of this cartpos
    assert reader is not None and sum(reader.counts().values()) == n
    reader.close()
    size = store.stat().st_size
    return {"runs": n, "cells": cells, "schema_version": SCHEMA_VERSION, "file_bytes": size,
            "file_bytes_per_run": round(size / n, 1),
            "pages_bytes_per_run": {k: round(v / n, 1) for k, v in sorted(pages.items())},
            "data_bytes_per_run": round(data / n, 1),
            "raw_bytes_per_run": {"metrics": round(raw_metrics / n, 1),
                                  **{k: round(v / n, 1) for k, v in raw.items()}}}


def measure(runs: int) -> dict:
    """Train ``runs`` seeds of the paper's study into a fresh store; its :func:`breakdown`."""
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "paper.sqlite"
        subprocess.run([sys.executable, "-m", "cartpos.cli.main", "study", "run", "paper",
                        "--seeds", f"0:{runs}", "--store", str(store), "--no-progress"],
                       env=ENV, check=True, capture_output=True)
        return breakdown(store)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="seeds of each cell (200)")
    ap.add_argument("--store", default=None, help="measure this store instead of training one")
    ap.add_argument("--origin", default=None,
                    help="with --store: the command that wrote it (kept in the record)")
    ap.add_argument("--json", default=str(Path(__file__).with_name("store_bytes.json")),
                    help="record (benchmarks/store_bytes.json)")
    args = ap.parse_args(argv)
    start = [round(x, 2) for x in os.getloadavg()]
    res = breakdown(Path(args.store)) if args.store else measure(args.runs)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    words = list(sys.argv[1:] if argv is None else argv)
    if args.store:  # the store's folder is this machine's: the record names the file only
        words = [Path(w).name if w == args.store else w for w in words]
    res.update({"benchmark": "store_bytes", "unit": "bytes per run (file size / runs)",
                "value": res["file_bytes_per_run"], "origin": args.origin or "study run paper",
                "command": "python benchmarks/store_bytes.py " + " ".join(words),
                "commit": commit, "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
                "cores": os.cpu_count(), "load_start": start,
                "load_end": [round(x, 2) for x in os.getloadavg()]})
    print(f"{res['runs']} runs: {res['file_bytes_per_run']:.0f} bytes per run in the file "
          f"({res['file_bytes_per_run'] / 1024:.2f} KiB), data blob "
          f"{res['data_bytes_per_run']:.0f}")
    for k, v in res["raw_bytes_per_run"].items():
        print(f"  raw {k:20s} {v:8.1f}")
    for k, v in res["pages_bytes_per_run"].items():
        print(f"  pages {k:26s} {v:8.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, sort_keys=True) + "\n",
                                   encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
