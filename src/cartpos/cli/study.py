"""``cartpos study``: run a study file into its store, show its status, report, export.

``FILE`` is a study file (TOML, see :mod:`cartpos.study.spec`) or the name of a built-in study
(listed below, from the folder of shipped studies). The store defaults to
``results/<study name>.sqlite`` below the current folder.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from cartpos.cli.common import (
    add_chunk_args,
    add_engine_arg,
    add_force_arg,
    check_chunk_args,
    engine_option,
)

STUDY_ENGINES = ("auto", "reference")
"""The ``--engine`` words ``study run`` takes (the runner picks compiled where it can)."""


def add_parser(sub) -> None:
    """Register the ``study`` subcommand and its own subcommands."""
    p = sub.add_parser("study", help="run, report and export studies (grids of runs over seeds)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    plain_help = p.format_help

    def format_help() -> str:  # the shipped studies are read when the help is shown
        p.description = __doc__ + "\n" + shipped_list()
        return plain_help()

    p.format_help = format_help
    ss = p.add_subparsers(dest="study_command", required=True, parser_class=type(p))

    def common(q) -> None:
        q.add_argument("file", metavar="FILE", help="study file (TOML) or built-in study name")
        q.add_argument("--store", default=None,
                       help="SQLite store (default results/<study name>.sqlite)")
        q.add_argument("--seeds", default=None, metavar="A:B",
                       help="override the file's seed range: seeds A .. B-1")

    r = ss.add_parser("run", help="train every missing run into the store (resumable)")
    common(r)
    add_chunk_args(r, "the file's chunk_size, 256")
    r.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_engine_arg(r, STUDY_ENGINES, hidden=True)
    r.set_defaults(func=run)

    s = ss.add_parser("status", help="runs done and missing per arm")
    common(s)
    s.add_argument("--json", action="store_true", help="print the status as JSON")
    s.set_defaults(func=status)

    rep = ss.add_parser("report", help="the comparison report (Markdown, HTML, JSON, PNG)")
    common(rep)
    rep.add_argument("--out", default=None,
                     help="report folder (default results/<study name>-report)")
    rep.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_force_arg(rep)
    rep.set_defaults(func=report)

    e = ss.add_parser("export", help="every run as one tidy table (CSV or Parquet)")
    common(e)
    e.add_argument("--format", required=True, choices=("csv", "parquet"), help="csv or parquet")
    e.add_argument("--out", default=None,
                   help="output file (default results/<study name>.csv or .parquet); a new "
                        "file or a previous export of cartpos, never the store or the study "
                        "file")
    e.add_argument("--force", action="store_true",
                   help="also replace a regular file that is not a previous export (never "
                        "a store, a study file, a folder or a device)")
    e.set_defaults(func=export)


def shipped_list() -> str:
    """The built-in studies as help text: one line each, name and title, from the folder."""
    from cartpos.study.spec import shipped_titles

    titles = shipped_titles()
    width = max(map(len, titles))
    return "built-in studies:\n" + "\n".join(f"  {name:<{width}}  {title}"
                                              for name, title in titles.items())


def _load(args: argparse.Namespace, check: bool = True, must_exist: bool = False):
    """The study and its store path, the store (if any) checked.

    With ``check`` the store must also belong to the study
    (:meth:`cartpos.study.store.Store.check_study`); with ``must_exist`` a store that does
    not exist is refused (a reader that would write a file from it: ``report``, ``export``;
    ``status`` says "not created yet" instead).
    """
    from cartpos.study.spec import load_study, parse_seed_range
    from cartpos.study.store import StoreError, check_store_path, open_reader

    seeds = parse_seed_range(args.seeds, "--seeds") if args.seeds is not None else None
    if args.store is not None:
        check_store_path(args.store)
    study = load_study(args.file, seeds=seeds)
    store = Path(args.store) if args.store is not None else study.default_store()
    if must_exist and not os.path.exists(store):
        raise StoreError(f"store {str(store)!r} does not exist; run 'cartpos study run "
                         f"{args.file}{'' if args.store is None else ' --store ' + args.store}' "
                         "first, or give the --store it was run into")
    if check:
        reader = open_reader(store, study)
        if reader is not None:
            reader.close()
    return study, store


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos study run``."""
    from cartpos.study.runner import run_study

    study, store = _load(args, check=False)  # run_study checks the store
    check_chunk_args(args)
    with contextlib.ExitStack() as stack:
        backend = None
        if args.backend == "ray":
            from cartpos.study.ray_backend import RayBackend

            backend = stack.enter_context(RayBackend(args.ray_address,
                                                     log_to_driver=not args.no_progress))
        res = run_study(study, store, backend=backend, chunk_size=args.chunk_size,
                        progress=not args.no_progress,
                        engine=engine_option(args.engine, STUDY_ENGINES))
    where = "" if backend is None else f" on {backend.nodes_used()} Ray node(s)"
    sys.stdout.write(f"study {study.name} ({_integrators(study)}): {res.total} runs in "
                     f"{res.store} ({res.new} new in {res.chunks} chunks{where}, "
                     f"{res.seconds:.1f} s)\n")
    return 0


def _integrators(study) -> str:
    """``"integrators paper-code, euler"``: what the study's runs are integrated with."""
    from cartpos.study.spec import describe_integrators

    return describe_integrators(study.integrators)


def status_record(study, store_path: Path) -> dict:
    """Runs done and missing per arm and cell, JSON-ready."""
    from cartpos.study.store import open_reader

    store = open_reader(store_path, study)
    try:
        counts = {}
        if store is not None:
            for c in study.cells:
                counts[c.config_id] = len(store.done_seeds(c.config_id, study.seeds))
    finally:
        if store is not None:
            store.close()
    arms = []
    for arm in study.arms:
        cells = [{"stratum": c.stratum, "integrator": c.config.integrator,
                  "config_id": c.config_id, "done": counts.get(c.config_id, 0)}
                 for c in study.arm_cells(arm)]
        total = len(cells) * len(study.seeds)
        done = sum(c["done"] for c in cells)
        arms.append({"arm": arm, "done": done, "missing": total - done, "cells": cells})
    done = sum(a["done"] for a in arms)
    return {"study": study.name, "store": str(store_path), "exists": store_path.exists(),
            "integrators": list(study.integrators),
            "seeds": [study.seeds.start, study.seeds.stop], "done": done,
            "missing": study.n_runs - done, "total": study.n_runs, "arms": arms}


def status(args: argparse.Namespace) -> int:
    """Run ``cartpos study status``."""
    from cartpos.cli.common import print_json

    study, store = _load(args)
    rec = status_record(study, store)
    if args.json:
        print_json(rec)
        return 0
    where = str(store) if rec["exists"] else f"{store} (not created yet)"
    lines = [f"study {study.name}: {rec['done']} of {rec['total']} runs done, "
             f"{rec['missing']} missing (seeds {study.seeds.start}..{study.seeds.stop - 1}; "
             f"{_integrators(study)}; store {where})"]
    width = max(len(a["arm"]) for a in rec["arms"])
    for a in rec["arms"]:
        lines.append(f"  {a['arm']:<{width}}  {a['done']:>7} done  {a['missing']:>7} missing")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def report(args: argparse.Namespace) -> int:
    """Run ``cartpos study report``."""
    from cartpos.report.study_report import write_report

    study, store = _load(args, must_exist=True)
    out = Path(args.out) if args.out else Path("results") / f"{study.name}-report"
    res = write_report(study, store, out, progress=not args.no_progress, force=args.force)
    sys.stdout.write(f"study {study.name} ({_integrators(study)}): report of "
                     f"{res['runs']['done']} of {res['runs']['total']} runs in {out}/report.md "
                     "(and report.html, report.json, figures/)\n")
    return 0


def export(args: argparse.Namespace) -> int:
    """Run ``cartpos study export``."""
    from cartpos.study.export import export as do_export

    study, store = _load(args, must_exist=True)
    out = args.out if args.out is not None else \
        str(Path("results") / f"{study.name}.{args.format}")
    path = do_export(study, store, args.format, out, force=args.force)
    sys.stdout.write(f"study {study.name} ({_integrators(study)}): wrote {path}\n")
    return 0
