"""Run the study and write the whole report folder (the body of ``cartpos reproduce``).

The Q-learning runs are the study ``studies/paper.toml``, trained into its SQLite store
(default ``<out>/paper.sqlite``) by the study runner, so an interrupted or repeated
``cartpos reproduce`` trains only the runs the store lacks; the "Beyond the paper" section's
studies (``finer-voltages``, ``robustness``) keep their stores beside it. Files written into
``out`` (all together, or none: :func:`cartpos.infra.io.output_dir`): ``report.md``,
``report.html``, ``claims.json``, ``claims.csv``, ``per_seed.csv``, ``config.json``,
``timings.json``, ``reuse.json``, ``figures/`` (PNG + CSV per figure) and ``study/`` (the study's
comparison report, :mod:`cartpos.report.study_report`). ``claims.json`` depends only on the
settings (no times, paths or versions), so the same seeds give the same bytes.

A rerun builds again only what changed: the claims, the figures, the Baselines and Beyond
sections and the study report are each keyed by the content of their inputs (the stored runs
they read, the code, the options: :func:`part_keys`), and a part whose key is the previous
run's is linked from the previous set (:mod:`cartpos.report.reuse`, whose manifest is
``reuse.json``). ``report.md``, ``report.html``, ``config.json`` and ``timings.json`` are
always written again: they say what this run did and how long it took.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import pandas as pd

from cartpos.analysis.stats import CONFIDENCE, N_BOOT_PERCENTILE
from cartpos.infra.heartbeat import Heartbeat
from cartpos.infra.io import check_writable_dir, output_dir, write_csv, write_json, write_text
from cartpos.infra.resources import usable_cores
from cartpos.infra.version import __version__
from cartpos.infra.wallclock import wall_s
from cartpos.learn.train_config import PAPER_RUNS
from cartpos.report import claims as claims_mod
from cartpos.report.extra_sections import BEYOND_DIR, BEYOND_MAX_SEEDS, EXTRA_SECTIONS
from cartpos.report.figures import FigureFile, draw_all, figure_plan
from cartpos.report.findings import control_vs_q, dynamics_finding, reward_comparison
from cartpos.report.html import markdown_to_html
from cartpos.report.markdown import PAPER_TITLE, build_markdown
from cartpos.report.paper_study import (
    CONTROL_DT,
    EVAL_ALPHA,
    KPS,
    PAPER_STUDY,
    SHOWN_SEED,
    PaperStudy,
    Settings,
    run_paper_study,
)
from cartpos.report.progress import StageBar, measured_costs
from cartpos.report.reuse import REUSE_MANIFEST, Reuse, cells_digest, part_key, store_digest
from cartpos.report.study_report import render as render_study
from cartpos.report.study_report import render_costs

STUDY_DIR = "study"
"""Sub-folder of the report holding the study's comparison report."""

OUTPUT_FILES: tuple[str, ...] = (
    "report.md", "report.html", "claims.json", "claims.csv", "per_seed.csv", "config.json",
    "timings.json", REUSE_MANIFEST, "figures", "study",
)
"""Everything :func:`reproduce` writes into ``out``."""

HOOK_TITLES = {"baselines": "Baselines", "beyond": "Beyond the paper"}
"""Section titles used when a hook fails."""

FIGURES_PER_INTEGRATOR = len(KPS) + 3 * 4 + 1
"""P-controller figures, (learning curve + 3 samples) per reward, and the alpha figure."""


def config_record(study: PaperStudy) -> dict:
    """The run's configuration, for ``config.json``."""
    s = study.settings
    runs = {}
    for run in PAPER_RUNS:
        d = s.config(run, s.integrators[0], 0).to_dict()
        d.pop("integrator")
        d.pop("seed")
        runs[run] = {**d, "keep_samples": list(s.keep(run))}
    return {
        "command": "cartpos reproduce",
        "settings": s.to_dict(),
        "seeds": list(range(s.seeds)),
        "runs": runs,
        "controller": {"kp": list(KPS), "dt": CONTROL_DT, "clip": None, "steps": s.steps},
        "eval_alpha": EVAL_ALPHA,
        "shown_seed": SHOWN_SEED,
        "engine": study.engine,
        "cartpos_version": __version__,
        "verdict_rule": {"hold_fraction": claims_mod.HOLD_FRACTION,
                         "partly_fraction": claims_mod.PARTLY_FRACTION,
                         "n_boot": N_BOOT_PERCENTILE,
                         "confidence": CONFIDENCE},
    }


def per_seed_frame(study: PaperStudy) -> pd.DataFrame:
    """Every per-seed metric of every group, one row per (integrator, run, seed)."""
    frames = []
    for integ, groups in study.groups.items():
        for run, g in groups.items():
            n = g.batch.learning_curves.shape[0]
            d = {"integrator": [integ] * n, "run": [run] * n, "reward": [g.config.reward] * n,
                 "dt": [g.config.dt] * n, "seed": list(range(n))}
            d.update({k: v for k, v in g.per_seed.items()})
            frames.append(pd.DataFrame(d))
    return pd.concat(frames, ignore_index=True)


def _load_average() -> list[float] | None:
    """The machine's 1, 5 and 15 minute load averages (``None`` where unknown)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not on Linux
        return None


def _peak_rss_mib() -> float | None:
    """Peak resident memory of this process so far, in MiB (``None`` where unknown)."""
    try:
        import resource

        return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    except (ImportError, OSError):  # pragma: no cover - not on Linux
        return None


def default_store(out: Path | str) -> Path:
    """The paper study's store of a report folder: ``<out>/paper.sqlite``."""
    return Path(out) / f"{PAPER_STUDY}.sqlite"


def study_section(study: PaperStudy, store: Path) -> str:
    """A short section pointing at the study file, its store and its comparison report."""
    spec = study.spec
    return (f"## The study behind this report\n\nThe Q-learning runs are the study "
            f"`{spec.name}` (`studies/paper.toml`: {len(spec.arms)} arms x "
            f"{len(spec.seeds)} seeds), trained into the store `{store.name}` by "
            "`cartpos study run`'s runner: a repeated or interrupted `cartpos reproduce` "
            "trains only the runs the store lacks. Its comparison report (medians and IQMs "
            "with stratified bootstrap intervals, the probability of improvement for every "
            "pair of arms, performance profiles, learning curves and optimality gaps) is "
            f"`{STUDY_DIR}/report.md` (also `{STUDY_DIR}/report.html` and "
            f"`{STUDY_DIR}/report.json`).\n")


REPRODUCE_FILES: tuple[str, ...] = ("report.md", "report.html", "claims.json", "claims.csv",
                                    "per_seed.csv", "config.json", "timings.json", REUSE_MANIFEST)
"""Files :func:`reproduce` writes at the top of its folder (and folders: figures/, ...)."""

CLAIMS_FILES: tuple[str, ...] = ("claims.json", "claims.csv", "per_seed.csv")
"""The files of the report's ``claims`` part."""

FIGURES_DIR = "figures"
"""Sub-folder of the report holding the paper's figures (:func:`draw_all`)."""

REUSED_COST = 0.2
"""Seconds a reused part is expected to take (linking its files), for the progress bar."""


def part_keys(study: PaperStudy, store: Path, *, quick: bool, deep: bool, baselines: bool,
              beyond: bool, study_report: bool) -> dict[str, str]:
    """The key (:func:`~cartpos.report.reuse.part_key`) of each part the report builds.

    The claims, figures, Baselines and study report are keyed by the paper study's settings
    and stored runs (:func:`~cartpos.report.reuse.cells_digest`); the Beyond section, which
    trains its own studies, by its options and the rows of its stores (as they are now:
    after a run that built it they hold every run it needs).
    """
    runs = {"settings": study.settings.to_dict(), "engine": study.engine,
            "runs": cells_digest(study.cells or {})}
    keys = {"claims": part_key("claims", **runs), "figures": part_key("figures", **runs)}
    if baselines:
        keys["baselines"] = part_key("baselines", **runs)
    if beyond:
        keys["beyond"] = beyond_key(study.settings, store.parent, quick=quick, deep=deep)
    if study_report:
        keys["study report"] = part_key("study report", store=store.name, **runs)
    return keys


def beyond_key(settings: Settings, store_dir: Path, *, quick: bool, deep: bool) -> str:
    """The Beyond section's key: its options and the digests of its stores in ``store_dir``."""
    from cartpos.report.beyond import store_paths

    stores = {name: store_digest(path) for name, path in store_paths(store_dir, quick).items()}
    return part_key("beyond", seeds=min(settings.seeds, BEYOND_MAX_SEEDS),
                    integrators=list(settings.integrators), quick=quick, deep=deep,
                    stores=stores)


def built_section(name: str, hook, context: dict, bar: StageBar) -> tuple[str | None, bool]:
    """The section ``name`` built by its hook, and whether it built (a failure is reported).

    A failing hook must not lose the report: its section then says it failed and the
    warning goes to stderr.
    """
    try:
        return hook(context), True
    except Exception as exc:  # a section's failure must not lose the report
        bar.write(f"cartpos reproduce: warning: {name} section failed: "
                  f"{type(exc).__name__}: {exc}")
        return (f"## {HOOK_TITLES[name]}\n\nThis section failed to build: "
                f"`{type(exc).__name__}: {exc}`.\n"), False


def reproduce(
    settings: Settings,
    out: Path | str,
    *,
    baselines: bool = True,
    beyond: bool = True,
    deep: bool = False,
    progress: bool = True,
    store: Path | str | None = None,
    study_report: bool = True,
) -> dict:
    """Run the study and write the report folder.

    Parameters
    ----------
    settings : Settings
        Seeds, integrators and protocol.
    out : path
        The folder to write (created if needed; files in it are replaced only on success).
    baselines, beyond : bool
        Call the "Baselines" / "Beyond the paper" hooks (:mod:`cartpos.report.extra_sections`).
    deep : bool
        Ask the "Beyond the paper" provider to train its deep agents too (minutes).
    progress : bool
        Show a progress bar on stderr.
    store : path, optional
        The study's SQLite store (default :func:`default_store`).
    study_report : bool
        Also write the study's comparison report into ``study/``.

    Returns
    -------
    dict
        ``out``, ``report`` (path of ``report.md``), ``verdicts`` (integrator -> verdict ->
        count), ``timings``.
    """
    t0 = time.perf_counter()
    load_start = _load_average()
    out = check_writable_dir(Path(out))
    store = default_store(out) if store is None else Path(store)
    study = run_paper_study(settings, store, progress=progress)
    t_train = time.perf_counter() - t0
    n_fig = FIGURES_PER_INTEGRATOR * len(settings.integrators) + 1
    runs = settings.seeds * 3 * len(settings.integrators)
    deep_cost = 0.0
    if beyond and deep:
        from cartpos.report.beyond import STAGE_COSTS

        deep_cost = STAGE_COSTS["deep agents"]
    quick = settings.samples < 100 or settings.seeds < 10
    with Heartbeat("cartpos reproduce: checking what the last run built", enabled=progress):
        reuse = Reuse(out)
        keys = part_keys(study, store, quick=quick, deep=deep, baselines=baselines,
                         beyond=beyond, study_report=study_report)
        costs = measured_costs(out, runs, deep, deep_cost, {
            "study report": sum(render_costs(study.spec, study.cells).values())})
        stages = {name: REUSED_COST if reuse.matches(name, keys[name]) else costs[name]
                  for name in ("claims", "figures", "baselines", "beyond", "study report")
                  if name in keys}
    stages["report"] = costs["report"]
    bar = StageBar(stages, "cartpos reproduce", disable=not progress)
    try:
        with output_dir(out, owned=(BEYOND_DIR, STUDY_DIR)) as stage:
            with bar.stage("claims"):
                if not reuse.take("claims", keys["claims"], stage):
                    built = claims_mod.evaluate_claims(study)
                    write_json(stage / "claims.json", built)
                    write_csv(stage / "claims.csv", pd.DataFrame(claims_mod.claims_rows(built)))
                    write_csv(stage / "per_seed.csv", per_seed_frame(study))
                    reuse.keep("claims", keys["claims"], stage, CLAIMS_FILES)
                # the report reads the claims as written, so a rerun that reuses them
                # writes the same report
                items = json.loads((stage / "claims.json").read_text(encoding="utf-8"))
            t_fig = time.perf_counter()
            with bar.stage("figures"):
                if reuse.take("figures", keys["figures"], stage):
                    figures = [FigureFile(**f) for f in reuse.data("figures")]
                else:
                    assert len(figure_plan(study)) == n_fig
                    drawn = [0]

                    def one_figure(k: int = 1) -> None:
                        drawn[0] += k
                        bar.part(drawn[0] / n_fig)

                    figures = draw_all(study, stage, progress=one_figure)
                    reuse.keep("figures", keys["figures"], stage, [FIGURES_DIR],
                               [dataclasses.asdict(f) for f in figures])
            t_fig = time.perf_counter() - t_fig
            dyn = dynamics_finding(study)
            comp = reward_comparison(study)
            cvq = control_vs_q(study)
            context = {"study": study, "out_dir": stage, "seeds": settings.seeds,
                       "integrators": list(settings.integrators), "quick": quick,
                       "voltages": study.group(settings.integrators[0], "R1").config.voltages,
                       "steps": settings.steps, "deep": deep, "store_dir": store.parent,
                       "progress": bar.part}
            extra = []
            hook_s = {}
            for name, hook in EXTRA_SECTIONS.items():
                if name not in keys:
                    continue
                t_hook = time.perf_counter()
                with bar.stage(name):
                    if reuse.take(name, keys[name], stage):
                        section = reuse.data(name)
                    else:
                        section, built = built_section(name, hook, context, bar)
                        if built:  # keyed by its stores as they are now, holding its runs
                            key = keys[name] if name != "beyond" else beyond_key(
                                settings, store.parent, quick=quick, deep=deep)
                            reuse.keep(name, key, stage, [BEYOND_DIR] if name == "beyond"
                                       else [], section)
                if section:
                    extra.append(section)
                hook_s[name] = time.perf_counter() - t_hook
            if study_report:
                t_study = time.perf_counter()
                with bar.stage("study report"):
                    if not reuse.take("study report", keys["study report"], stage):
                        (stage / STUDY_DIR).mkdir()
                        render_study(study.spec, study.cells, stage / STUDY_DIR, store.name,
                                     progress=bar.part)
                        reuse.keep("study report", keys["study report"], stage, [STUDY_DIR])
                    extra.append(study_section(study, store))
                hook_s["study"] = time.perf_counter() - t_study
            with bar.stage("report"):
                timing = {"total_s": time.perf_counter() - t0, "wall_s": wall_s(t0),
                          "train_s": t_train,
                          "figures_s": t_fig, "sections_s": hook_s,
                          "reused": list(reuse.reused),
                          "cores": usable_cores(), "engine": study.engine, "runs": runs,
                          "trained_runs": study.trained_runs, "engine_s": study.engine_s,
                          "deep": deep,
                          "load_average": {"start": load_start, "end": _load_average()}}
                md = build_markdown(study, items, dyn, comp, cvq, figures, extra, timing)
                write_text(stage / "report.md", md)
                write_text(stage / "report.html",
                           markdown_to_html(md, stage, title=PAPER_TITLE))
                write_json(stage / "config.json", config_record(study))
                reuse.write(stage)
                timing["total_s"] = time.perf_counter() - t0
                timing["wall_s"] = wall_s(t0)  # the command's: start-up and imports included
                timing["peak_rss_mib"] = _peak_rss_mib()
                write_json(stage / "timings.json", timing)
    finally:
        bar.close()
    verdicts = {}
    for integ in settings.integrators:
        c = {v: 0 for v in claims_mod.VERDICTS}
        for it in items:
            c[it["measured"][integ]["verdict"]] += 1
        verdicts[integ] = c
    return {"out": str(out), "report": str(out / "report.md"), "store": str(store),
            "verdicts": verdicts, "timings": timing}
