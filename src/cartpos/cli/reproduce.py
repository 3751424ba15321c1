"""``cartpos reproduce``: run the paper's whole study and write the report.

The Q-learning runs are the study file ``studies/paper.toml``, trained into its store
(``<out>/paper.sqlite`` unless ``--store``) as ``cartpos study run`` would: a rerun trains only
the runs the store lacks. The claims, figures and sections are computed from the store.
"""

from __future__ import annotations

import argparse
import sys

from cartpos.cli.common import (
    add_engine_arg,
    add_force_arg,
    engine_option,
    integrators_option,
    out_option,
    positive_int,
    seeds_option,
)
from cartpos.errors import ConfigError
from cartpos.infra.io import claim_output
from cartpos.infra.resources import check_memory, study_memory
from cartpos.learn.train_config import PAPER_RUNS
from cartpos.report.defaults import (
    DEFAULT_SEEDS_ENGINE,
    DEFAULT_SEEDS_REFERENCE,
    STUDY_INTEGRATORS,
)


def add_parser(sub) -> None:
    """Register the ``reproduce`` subcommand."""
    p = sub.add_parser(
        "reproduce", help="run the paper's whole study and write the report",
        description=__doc__.splitlines()[0] + " Writes report.md, report.html, claims.json, "
        "claims.csv, per_seed.csv, config.json, timings.json, reuse.json, figures/ and study/ into "
        "--out; the runs are stored in --store (default <out>/paper.sqlite), so a rerun "
        "resumes, and a part whose inputs did not change (its key in reuse.json) is reused, "
        "not built again.")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--seeds", default=None, metavar="0:N",
                   help=f"the seeds 0 .. N-1, written 0:N or just N (default "
                        f"{DEFAULT_SEEDS_ENGINE} with the compiled engine, "
                        f"{DEFAULT_SEEDS_REFERENCE} without)")
    p.add_argument("--integrator", action="append", default=None, metavar="NAME",
                   help="an integrator to study; repeat it (or give a comma list) for several "
                        f"(default {', '.join(STUDY_INTEGRATORS)})")
    p.add_argument("--integrators", nargs="+", dest="integrators_old", default=None,
                   metavar="NAME", help=argparse.SUPPRESS)  # the old spelling of --integrator
    p.add_argument("--samples", type=int, default=100, help=argparse.SUPPRESS)
    add_engine_arg(p, hidden=True)
    p.add_argument("--no-baselines", action="store_true",
                   help="leave out the Baselines section (cartpos.control.optimal)")
    p.add_argument("--no-beyond", action="store_true",
                   help="leave out the Beyond-the-paper section")
    p.add_argument("--no-study-report", action="store_true",
                   help="leave out the study's comparison report (study/)")
    p.add_argument("--deep", action="store_true",
                   help="also train the deep agents of the Beyond section: DQN, PPO, SAC and TD3 "
                        "on 10 seeds each (long: docs/beyond.md gives the measured time of such "
                        "a run; needs cartpos[deep])")
    p.add_argument("--store", default=None,
                   help="the paper study's SQLite store (default <out>/paper.sqlite); a "
                        "rerun trains only the runs it lacks")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_force_arg(p)
    p.set_defaults(func=run)


def settings_from_args(args: argparse.Namespace):
    """The checked :class:`~cartpos.report.paper_study.Settings` of the parsed arguments."""
    from cartpos.report.paper_study import Settings, default_seeds

    engine = engine_option(args.engine)
    if args.deep:  # the extra first, whatever --seeds: never a run whose deep section vanishes
        from cartpos.deep.extra import require_deep

        require_deep()
    if args.seeds is None:
        seeds = DEFAULT_SEEDS_REFERENCE if engine == "reference" else default_seeds()
    else:
        seeds = seeds_option(args.seeds, count_ok=True)
        if seeds.start != 0:
            raise ConfigError(f"--seeds {args.seeds!r}: reproduce trains the seeds 0 .. N-1 "
                              "(its claims are over them); give --seeds 0:N or N")
        seeds = len(seeds)
    positive_int("--samples", args.samples)
    if args.integrator is not None and args.integrators_old is not None:
        raise ConfigError("give --integrator (repeatable) or the old --integrators, not both")
    names = args.integrator or args.integrators_old or list(STUDY_INTEGRATORS)
    return Settings(seeds=seeds, integrators=integrators_option(names),
                    samples=args.samples, engine=engine)


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos reproduce``: check every argument, then run the study and the report."""
    from cartpos.report.build import REPRODUCE_FILES, reproduce

    out = out_option(args.out)
    settings = settings_from_args(args)
    kept = max(len(settings.keep(run)) for run in PAPER_RUNS)
    runs = settings.seeds * len(PAPER_RUNS) * len(settings.integrators)
    check_memory(study_memory(runs, settings.samples, settings.rounds, settings.steps, kept),
                 f"reproduce --seeds {settings.seeds} ({runs:,} training runs)",
                 "use fewer seeds or integrators")
    with claim_output(out, REPRODUCE_FILES, force=args.force):
        res = reproduce(settings, out, baselines=not args.no_baselines,
                        beyond=not args.no_beyond, deep=args.deep,
                        progress=not args.no_progress, store=args.store,
                        study_report=not args.no_study_report)
    t = res["timings"]
    lines = [f"cartpos reproduce: {settings.seeds} seeds x {len(settings.integrators)} "
             f"integrators ({t['runs']} runs, engine {t['engine']}, store {res['store']}) "
             f"in {t.get('wall_s', t['total_s']):.1f} s wall"]
    for integ, c in res["verdicts"].items():
        lines.append(f"  {integ:>13}: " + ", ".join(f"{n} {v}" for v, n in c.items()))
    lines.append(f"report: {res['report']} (and report.html, claims.json, figures/ in "
                 f"{res['out']})")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
