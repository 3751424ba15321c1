"""``cartpos reproduce``: run the paper's whole study and write the report."""

from __future__ import annotations

import argparse
import sys

from cartpos.report.study import (
    DEFAULT_SEEDS_ENGINE,
    DEFAULT_SEEDS_REFERENCE,
    STUDY_INTEGRATORS,
    Settings,
    default_seeds,
)


def _integrators(values: list[str]) -> tuple[str, ...]:
    names: list[str] = []
    for v in values:
        names += [p.strip() for p in v.split(",") if p.strip()]
    return tuple(names)


def add_parser(sub) -> None:
    """Register the ``reproduce`` subcommand."""
    p = sub.add_parser(
        "reproduce", help="run the paper's whole study and write the report",
        description=__doc__ + " Writes report.md, report.html, claims.json, claims.csv, "
        "per_seed.csv, config.json, timings.json and figures/ into --out.")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"number of seeds 0..N-1 (default {DEFAULT_SEEDS_ENGINE} with the "
                        f"compiled engine, {DEFAULT_SEEDS_REFERENCE} without)")
    p.add_argument("--integrators", nargs="+", default=list(STUDY_INTEGRATORS),
                   metavar="NAME", help=f"integrators (default {' '.join(STUDY_INTEGRATORS)})")
    p.add_argument("--samples", type=int, default=100, help=argparse.SUPPRESS)
    p.add_argument("--engine", default="auto", help=argparse.SUPPRESS)
    p.add_argument("--no-baselines", action="store_true",
                   help="leave out the Baselines section (cartpos.optimal)")
    p.add_argument("--no-beyond", action="store_true",
                   help="leave out the Beyond-the-paper section")
    p.add_argument("--deep", action="store_true",
                   help="also train the deep agents of the Beyond section (several minutes)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos reproduce``."""
    from cartpos.report.build import reproduce

    seeds = args.seeds
    if seeds is None:
        seeds = DEFAULT_SEEDS_REFERENCE if args.engine == "reference" else default_seeds()
    settings = Settings(seeds=seeds, integrators=_integrators(args.integrators),
                        samples=args.samples, engine=args.engine)
    res = reproduce(settings, args.out, baselines=not args.no_baselines,
                    beyond=not args.no_beyond, deep=args.deep, progress=not args.no_progress)
    t = res["timings"]
    lines = [f"cartpos reproduce: {settings.seeds} seeds x {len(settings.integrators)} "
             f"integrators ({t['runs']} runs, engine {t['engine']}) in {t['total_s']:.1f} s"]
    for integ, c in res["verdicts"].items():
        lines.append(f"  {integ:>13}: " + ", ".join(f"{n} {v}" for v, n in c.items()))
    lines.append(f"report: {res['report']} (and report.html, claims.json, figures/ in "
                 f"{res['out']})")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
