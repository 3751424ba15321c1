"""Forensics: which implementation of the described algorithm gives the published agents.

The paper's Q-learning figures come from the ``paper-code`` update, but under it agents that
follow the text reach the optimum, not the published behaviour. This module declares a search
over the implementation details the text leaves open (the variant switches of
:class:`cartpos.learn.train_config.TrainConfig`, documented in :mod:`cartpos.learn.qlearning`),
measures each variant against every published mark, and renders ``docs/forensics.md``.

A declared search, not a fit
----------------------------
:data:`DIMENSIONS` lists, for each open detail, the alternatives to the text's reading, each
fixed before any run from the text or from the convention it would follow (no value is tuned
to the paper's numbers). The search is every single alternative and every pair of
alternatives of two different dimensions (:func:`declared_variants`), each for R1 (dt 0.2 s),
R2 (dt 0.1 s) and R3 (dt 0.2 s) under ``paper-code``; the single alternatives also run under
``euler`` for contrast. ``studies/forensics.toml`` is :func:`study_toml`, written once and
shipped; a test checks that the file is exactly this declaration.

Marks
-----
:data:`MARKS` are the paper's published observations of its agents, each a per-seed statement
with the tolerance the claims report uses for it (:mod:`cartpos.report.claims`: 5% on rewards,
+-10 samples on "after about k samples", the claims' cycle and step tests), and a per-seed
quantity whose median is compared with the published value. :func:`evaluate` gives, for every
variant and mark, the share of seeds that reproduce it (with its Clopper-Pearson interval,
:func:`cartpos.analysis.stats.binomial_share` of the per-seed 0/1: 0 of 200 seeds bounds the share
below 1.8%, not at 0) and the distance of the median to the published value.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cartpos.analysis.stats import binomial_share, fraction_holding
from cartpos.learn.train_config import VARIANT_DEFAULTS, TrainConfig
from cartpos.report.claims import REWARD_REL_TOL, SAMPLES_TOL, paper
from cartpos.report.number_format import pct_end
from cartpos.report.paper_study import per_seed_metrics, same_set

STUDY_NAME = "forensics"
"""The shipped study file's name (``studies/forensics.toml``)."""

SEEDS = "0:200"
"""Seeds of every cell of the declared search."""

RUNS: dict[str, dict] = {
    "R1": {"reward": "quadratic", "dt": 0.2, "exit_within": 10},
    "R2": {"reward": "tent", "dt": 0.1, "exit_within": 40},
    "R3": {"reward": "sparse", "dt": 0.2, "exit_within": 10},
}
"""The paper's three runs, as in ``studies/paper.toml``."""

NO_ZERO = (-5.0, -4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 4.0, 5.0)
"""The paper's action set without 0 V."""

DIMENSIONS: dict[str, tuple[tuple[str, dict], ...]] = {
    "ties": (("ties last", {"ties": "last"}), ("ties random", {"ties": "random"})),
    "reward": (("reward of state left", {"reward_of": "left"}),),
    "leave": (("bootstrap on leaving", {"on_leave": "bootstrap"}),),
    "cut": (("no bootstrap at step 50", {"on_cut": "terminal"}),),
    "q_init": (("Q starts at 1", {"q_init": 1.0}), ("Q starts at -1", {"q_init": -1.0})),
    "clock": (
        # n_train in the clock's units: the text's 30000 steps at 50 steps a round (600
        # rounds, 20 samples), or the whole protocol (3000 rounds, 100 samples)
        ("epsilon per round, n_train 600", {"eps_clock": "round", "n_train": 600}),
        ("epsilon per round, n_train 3000", {"eps_clock": "round", "n_train": 3000}),
        ("epsilon per sample, n_train 20", {"eps_clock": "sample", "n_train": 20}),
        ("epsilon per sample, n_train 100", {"eps_clock": "sample", "n_train": 100}),
    ),
    "state": (("state rounded to 0.1 m", {"state": "round:0.1"}),
              ("state rounded to 1 m", {"state": "round:1"})),
    "actions": (("no 0 V action", {"voltages": NO_ZERO}),),
    "bounds": (("bounds checked before the reward", {"bounds_check": "before"}),),
}
"""Each open detail of the implementation and its alternatives to the text's reading."""

TEXT = "as the text reads"
"""Label of the variant with every switch at its default."""

INTEGRATOR = "paper-code"
"""The physics of the published Q-learning figures: the whole search runs under it."""

CONTRAST = "euler"
"""The physics of the text: the single alternatives run under it too, for contrast."""


@dataclass(frozen=True)
class Variant:
    """One implementation variant: a label and the config fields it sets."""

    label: str
    fields: tuple[tuple[str, object], ...]

    @property
    def size(self) -> int:
        """How many alternatives it combines (0: the text, 1: single, 2: pair)."""
        return 0 if not self.fields else self.label.count(" + ") + 1

    def config(self, run: str, integrator: str, seeds: int = 0) -> TrainConfig:
        """The :class:`TrainConfig` of this variant for paper run ``run``."""
        base = {k: v for k, v in RUNS[run].items() if k != "exit_within"}
        return TrainConfig(integrator=integrator, **base, **dict(self.fields), seed=seeds)


def declared_variants() -> list[Variant]:
    """The text, every single alternative, and every pair from two different dimensions."""
    singles = [(dim, label, fields) for dim, alts in DIMENSIONS.items()
               for label, fields in alts]
    out = [Variant(TEXT, ())]
    out += [Variant(label, tuple(fields.items())) for _, label, fields in singles]
    for (d1, l1, f1), (d2, l2, f2) in itertools.combinations(singles, 2):
        if d1 != d2:
            out.append(Variant(f"{l1} + {l2}", tuple({**f1, **f2}.items())))
    return out


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return '"' + ",".join(f"{x:g}" for x in v) + '"'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def arm_name(run: str, integrator: str, variant: Variant) -> str:
    """The study arm of ``variant`` for ``run`` under ``integrator``."""
    return f"{run} | {integrator} | {variant.label}"


def study_toml() -> str:
    """The text of ``studies/forensics.toml``: the declared search as a study file."""
    lines = [
        "# Forensics (issue 22): which implementation of the described algorithm gives the",
        "# paper's published agents? A declared search, written before any run by",
        "# cartpos.report.forensics.study_toml(): every alternative of DIMENSIONS and every pair",
        "# of alternatives from two different dimensions, for R1-R3 under paper-code; the single",
        "# alternatives also under euler, for contrast. Do not edit by hand (a test checks it).",
        f'name = "{STUDY_NAME}"',
        'title = "Forensics: implementation variants against the published agents"',
        f'seeds = "{SEEDS}"',
        "",
        "[base]  # the paper's protocol",
        "samples = 100",
        "rounds = 30",
        "steps = 50",
        "lr = 0.05",
        "gamma = 0.9",
        'schedule = "lin"',
        "",
    ]
    for variant in declared_variants():
        for integ in (INTEGRATOR, CONTRAST):
            if integ == CONTRAST and variant.size > 1:
                continue
            for run, spec in RUNS.items():
                lines += ["[[arm]]", f'name = "{arm_name(run, integ, variant)}"',
                          f'integrator = "{integ}"']
                lines += [f"{k} = {_toml_value(v)}" for k, v in spec.items()]
                lines += [f"{k} = {_toml_value(v)}" for k, v in variant.fields]
                lines.append("")
    return "\n".join(lines)


def parse_arm(name: str) -> tuple[str, str, str]:
    """``(run, integrator, variant label)`` of an arm named by :func:`arm_name`."""
    run, integ, label = name.split(" | ", 2)
    return run, integ, label


# ---------------------------------------------------------------------- marks
@dataclass(frozen=True)
class Mark:
    """A published observation of the paper's agents, checked per seed.

    Attributes
    ----------
    key : str
        Short id.
    run : str
        R1, R2 or R3.
    text : str
        What the paper shows.
    published : float
        The published value of :attr:`quantity`'s median.
    unit : str
    holds : callable
        ``holds(per_seed, metrics) -> bool array``: the seed reproduces the mark.
    quantity : callable
        ``quantity(per_seed, metrics) -> float array``: what the median is taken of.
    at_least : bool
        The mark is a threshold (``quantity > published``): the distance is how far the median
        falls short of it (0 when it passes).
    """

    key: str
    run: str
    text: str
    published: float
    unit: str
    holds: Callable
    quantity: Callable
    at_least: bool = False
    part: tuple[str, Callable] | None = None
    """A weaker statement shown beside it: ``(label, holds)`` (for a cycle: any start)."""


def _about(values, target: float, tol: float) -> np.ndarray:
    return np.abs(np.asarray(values, dtype=float) - target) <= tol + 1e-9


def _total(run: str, key: str) -> Mark:
    ref = float(paper(key))
    return Mark(f"{run}-total", run, f"{run}: total reward {ref:g} per trajectory", ref, "",
                lambda p, m: _about(p["total_reward"], ref, abs(ref) * REWARD_REL_TOL),
                lambda p, m: p["total_reward"])


def _cycle(run: str) -> Mark:
    cyc = tuple(paper(f"{run}_cycle"))
    start = float(paper(f"{run}_steady_start"))

    def holds(p, m):
        same = np.array([same_set(x["steady_positions"], cyc) for x in m], dtype=bool)
        return same & _about(p["steady_start"], start, 0.0) & (p["has_steady"] > 0)

    def quantity(p, m):  # the steady cycle's distance to the published one (m; none: inf)
        return np.array([_set_distance(x["steady_positions"], cyc) for x in m])

    def cycle_only(p, m):
        return np.array([same_set(x["steady_positions"], cyc) for x in m], dtype=bool)

    return Mark(f"{run}-cycle", run, f"{run}: steady cycle {{{', '.join(f'{c:g}' for c in cyc)}}}"
                f" from step {start:g}", 0.0, "m", holds, quantity,
                part=("the cycle, from any step", cycle_only))


def _set_distance(values, expected) -> float:
    """Hausdorff distance (m) of two position sets; inf when ``values`` is None."""
    if values is None:
        return math.inf
    a = np.asarray(values, dtype=float)
    b = np.asarray(expected, dtype=float)
    d = np.abs(a[:, None] - b[None, :])
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def _r3_at_r() -> Mark:
    start = float(paper("R3_steady_start"))

    def at_r(m, target=10.0):
        return np.array([same_set(x["steady_positions"], [target]) for x in m], dtype=bool)

    def holds(p, m):
        return at_r(m) & _about(p["steady_start"], start, 0.0) & (p["has_steady"] > 0)

    def quantity(p, m):  # the step from which the cart stays exactly at r (never: 50)
        return np.where(at_r(m) & (p["has_steady"] > 0), p["steady_start"], 50.0)

    return Mark("R3-at-r", "R3", f"R3: at r from step {start:g} and staying", start, "steps",
                holds, quantity, part=("at r, from any step", lambda p, m: at_r(m)
                                        & (p["has_steady"] > 0)))


def _exits(run: str) -> Mark:
    within = RUNS[run]["exit_within"]
    return Mark(f"{run}-exits", run, f"{run}: most carts of sample 1 leave within {within} "
                "steps", 0.5, "share", lambda p, m: p["exit_fraction"] > 0.5,
                lambda p, m: p["exit_fraction"], at_least=True)


def _trained(run: str) -> Mark:
    k = float(paper(f"{run}_converged"))
    return Mark(f"{run}-trained", run, f"{run}: training complete after about {k:g} samples",
                k, "samples",
                lambda p, m: (p["converged"] > 0) & _about(p["converged_after"], k, SAMPLES_TOL),
                lambda p, m: p["converged_after"])


MARKS: tuple[Mark, ...] = (
    _total("R1", "R1_total_reward"), _cycle("R1"),
    _total("R2", "R2_final_reward"), _cycle("R2"),
    _total("R3", "R3_final_reward"), _r3_at_r(),
    _exits("R1"), _exits("R2"), _exits("R3"),
    _trained("R1"), _trained("R2"), _trained("R3"),
)
"""The published marks, in the order of the issue."""

CLAIM_MARKS: dict[int, tuple[str, ...]] = {
    3: ("R1-trained",), 4: ("R1-total",), 5: ("R1-exits", "R2-exits", "R3-exits"),
    6: ("R1-cycle", "R1-total"), 7: ("R2-trained", "R2-total"), 8: ("R2-cycle",),
    9: ("R3-trained", "R3-total"), 10: ("R3-at-r",),
}
"""The claims of :mod:`cartpos.report.claims` about the published agents, and their marks.

The totals are the validation trajectory's (the paper's "total reward in this trajectory");
for claims 4, 7 and 9, which speak of the average reward at the end of training, they stand
for it.
"""


@dataclass
class Score:
    """How one variant fares on one mark under one integrator."""

    variant: str
    integrator: str
    share: float
    ci: tuple[float, float]
    median: float
    distance: float
    n: int
    part: float = math.nan


def score(mark: Mark, per_seed: dict, metrics: list[dict], variant: str, integ: str,
          seed: int = 0) -> Score:
    """Share of seeds reproducing ``mark``, its interval, the median and its distance."""
    ok = np.asarray(mark.holds(per_seed, metrics), dtype=bool)
    q = np.asarray(mark.quantity(per_seed, metrics), dtype=float)
    share = fraction_holding(ok)
    e = binomial_share(ok)
    ci = (math.nan, math.nan) if e.value is None else (e.low, e.high)
    finite = q[~np.isnan(q)]
    med = float(np.median(finite)) if finite.size else math.nan
    if mark.at_least:
        dist = max(0.0, mark.published - med) if math.isfinite(med) else math.inf
    else:
        dist = abs(med - mark.published) if not math.isnan(med) else math.inf
    part = math.nan
    if mark.part is not None:
        part = fraction_holding(np.asarray(mark.part[1](per_seed, metrics), dtype=bool))
    return Score(variant, integ, share, ci, med, dist, int(ok.size), part)


def evaluate(spec, cells) -> dict[str, list[Score]]:
    """Every variant's :class:`Score` on every mark: ``{mark key: scores}``, best first.

    ``spec`` is the study (:func:`cartpos.study.spec.load_study` of the forensics file) and
    ``cells`` its stored runs (:func:`cartpos.study.results.load_cells` with the arrays
    ``sample1_lengths`` and ``sample1_exits``). Ranked by share of seeds (descending), then
    by distance of the median (ascending), then by how few alternatives the variant combines.
    """
    by_run: dict[tuple[str, str], dict[str, tuple[dict, list[dict]]]] = {}
    for cell in spec.cells:
        runs = cells[cell.config_id]
        if len(runs) == 0:
            continue
        run, integ, label = parse_arm(cell.name)
        by_run.setdefault((run, integ), {})[label] = (per_seed_metrics(runs), runs.metrics)
    sizes = {v.label: v.size for v in declared_variants()}
    out: dict[str, list[Score]] = {}
    for j, mark in enumerate(MARKS):
        scores = []
        for (run, integ), variants in by_run.items():
            if run != mark.run:
                continue
            for label, (p, m) in variants.items():
                scores.append(score(mark, p, m, label, integ, seed=j))
        scores.sort(key=lambda s: (-s.share, s.distance, sizes.get(s.variant, 9), s.variant,
                                   s.integrator))
        out[mark.key] = scores
    return out


def variant_of(config: TrainConfig) -> dict:
    """The variant fields of ``config`` that differ from the text (besides state and actions)."""
    d = {k: getattr(config, k) for k in VARIANT_DEFAULTS if getattr(config, k) !=
         VARIANT_DEFAULTS[k]}
    if config.state != "exact":
        d["state"] = config.state
    return d


# ---------------------------------------------------------------------- the page
READINGS: tuple[tuple[str, str, str], ...] = (
    ("greedy ties (`ties`)", "first: the lowest action index",
     "the text writes argmax_a Q(s_t, a) and nothing on ties; numpy's and Python's argmax "
     "return the first maximum, and an unseen state then applies -5 V"),
    ("reward of a transition (`reward_of`)", "of the state reached, R(x_{t+1})",
     "the update pairs r_t with the move from s_t to s_{t+1}, and the reward functions are "
     "written of the position the cart is at"),
    ("leaving the track (`on_leave`)", "terminal: the target is r_t",
     "\"the round ends if the cart goes out of bounds\": nothing follows to bootstrap from"),
    ("the 50th step (`on_cut`)", "bootstrap from the state reached",
     "the round is cut by a clock, not ended by the cart, so the future still counts"),
    ("initial Q-values (`q_init`)", "0", "\"Q(s, a) is initialized to 0 for all s, a\""),
    ("epsilon's clock (`eps_clock`)", "per step, n_train = 30000 steps",
     "\"the equation for updating epsilon after every time step\", \"n_train = 30000 is "
     "the number of time steps\""),
    ("state keys (`state`)", "exact: the float position",
     "\"the state s refers to the position x of the cart\"; no rounding or binning is named"),
    ("action set (`voltages`)", "the 11 integers -5 .. 5 V",
     "\"the voltage V(t) is an integer between -5 and 5\""),
    ("bounds check (`bounds_check`)", "after the reward: the leaving step is rewarded",
     "the text computes s_{t+1} and its reward at every time step, then ends the round when "
     "x leaves [-10, 20]"),
)
"""What cartpos does today for each open detail, and why that is the reading of the text."""


def _pct(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{100 * x:.0f}%"


def _num(x: float) -> str:
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    return f"{x:.4g}"


def _label(s: Score) -> str:
    return f"{s.variant} (`{s.integrator}`)"


def per_variant(results: dict[str, list[Score]]) -> dict[tuple[str, str], dict[str, Score]]:
    """``{(variant, integrator): {mark key: Score}}``."""
    out: dict[tuple[str, str], dict[str, Score]] = {}
    for key, scores in results.items():
        for s in scores:
            out.setdefault((s.variant, s.integrator), {})[key] = s
    return out


def best_for_claims(results: dict[str, list[Score]]) -> dict[int, tuple[Score | None, float]]:
    """The best variant of each claim of :data:`CLAIM_MARKS`, and its share.

    The best: the largest smallest share over the claim's marks (ties: the smaller total
    distance, then the fewer alternatives).
    """
    table = per_variant(results)
    out: dict[int, tuple[Score | None, float]] = {}
    for cid, keys in CLAIM_MARKS.items():
        best, best_key = None, None
        for (variant, integ), marks in table.items():
            if not all(k in marks for k in keys):
                continue
            low = min(marks[k].share for k in keys)
            dist = sum(marks[k].distance for k in keys)
            key = (-low, dist, variant.count(" + "), variant, integ)
            if best_key is None or key < best_key:
                best, best_key = marks[keys[0]], key
        out[cid] = (best, -best_key[0] if best_key else 0.0)
    return out


def claim_lines(results: dict[str, list[Score]], partly: float) -> dict[int, str]:
    """One line per claim about the published agents: its best-matching variant, if any.

    A variant matches when it reproduces the claim's marks on at least ``partly`` of the seeds
    (the claims' "partly" fraction).
    """
    out = {}
    for cid, (s, share) in best_for_claims(results).items():
        if s is not None and share >= partly:
            out[cid] = (f"Best-matching implementation variant ([forensics](forensics.md)): "
                        f"{_label(s)}, reproducing it on {_pct(share)} of the seeds.")
        else:
            out[cid] = (f"Best-matching implementation variant ([forensics](forensics.md)): none "
                        f"of the declared search reproduces it on {_pct(partly)} of the seeds "
                        f"(best: {100 * share:.1f}%).")
    return out


def conclusion(results: dict[str, list[Score]], hold: float) -> list[str]:
    """What was found, plainly: the variants that reproduce every mark, some, or none."""
    table = per_variant(results)
    n_marks = len(MARKS)
    counts = {vi: sum(s.share >= hold for s in marks.values()) for vi, marks in table.items()}
    top = max(counts.values()) if counts else 0
    leaders = sorted(vi for vi, c in counts.items() if c == top)
    names = {m.key: m.text for m in MARKS}
    never = [names[k] for k, sc in results.items() if all(s.share == 0 for s in sc)]
    some = [names[k] for k, sc in results.items() if sc and sc[0].share >= hold]
    lines = []
    n_var = len({v for v, _ in table})
    runs = f"{n_var} variants run ({len(table)} with the contrast under `{CONTRAST}`)"
    if top == n_marks:
        lines.append(f"**Found.** Of the {runs}, {len(leaders)} reproduce every one of the "
                     f"{n_marks} published marks on at least {_pct(hold)} of their seeds: "
                     + "; ".join(f"{v} (`{i}`)" for v, i in leaders) + ".")
    else:
        lead = "; ".join(f"{v} (`{i}`)" for v, i in leaders[:5])
        more = f" and {len(leaders) - 5} more" if len(leaders) > 5 else ""
        lines.append(
            f"**None of the {runs} reproduces the paper's agents.** None reproduces all "
            f"{n_marks} published marks on {_pct(hold)} of its seeds; the best reproduce "
            f"{top} of {n_marks}: {lead}{more}.")
    lines.append(f"Marks that some variant reproduces on at least {_pct(hold)} of its seeds "
                 f"({len(some)} of {n_marks}): " + ("; ".join(some) or "none") + ".")
    lines.append(f"Marks that no seed of any variant reproduces ({len(never)} of {n_marks}): "
                 + ("; ".join(never) or "none") + ".")
    partial = []
    for mark in MARKS:
        sc = results.get(mark.key) or []
        if mark.part is None or not sc:
            continue
        best = max(sc, key=lambda x: (x.part, -x.distance))
        partial.append(f"{mark.part[0]} ({mark.text}): {_pct(best.part)} of the seeds of "
                       f"{_label(best)}")
    if partial:
        lines.append("The weaker statements, without the published step: " + "; ".join(partial)
                     + ".")
    if top < n_marks:
        lines.append(
            "So no single detail the text leaves open, and no pair of them, turns the "
            "described algorithm into the published agents: in this search the published "
            "figures are not what training typically gives under any of these readings. "
            "Either they show rare seeds (the shares above bound how rare), or the published "
            "code differs from the text in more than two of these details at once, or in a "
            "detail outside this search.")
    return lines


def render(results: dict[str, list[Score]], note: str, hold: float, partly: float,
           top: int = 5) -> str:
    """The markdown of ``docs/forensics.md``."""
    variants = declared_variants()
    n_pairs = sum(v.size == 2 for v in variants)
    n_single = sum(v.size == 1 for v in variants)
    out = ["# Forensics: which implementation gives the published agents?", "", note, "",
           "Under `paper-code`, agents that follow the paper's text reach the optimum, not the "
           "behaviour the paper publishes. Which detail of the implementation, left unstated, "
           "gives the published agents? Each detail is a run setting of `TrainConfig` "
           "(documented in `cartpos.learn.qlearning`), implemented in both engines to the bit.",
           "", "## What cartpos does today, and why", "",
           "| detail | cartpos (the default) | why it is the reading of the text |",
           "|---|---|---|"]
    out += [f"| {d} | {v} | {w} |" for d, v, w in READINGS]
    out += ["", "## The declared search", "",
            f"Fixed before any run (`studies/forensics.toml`, from "
            f"`cartpos.report.forensics.DIMENSIONS`): the text, {n_single} single alternatives "
            f"and {n_pairs} pairs of alternatives from two different details, "
            f"{len(variants)} variants in all, each for R1 (dt 0.2 s), R2 (dt 0.1 s) and R3 "
            f"(dt 0.2 s) under `{INTEGRATOR}`; the text and the single alternatives also under "
            f"`{CONTRAST}`. No continuous parameter is tuned to the paper's numbers.", "",
            "| detail | alternatives |", "|---|---|"]
    out += [f"| {dim} | " + "; ".join(label for label, _ in alts) + " |"
            for dim, alts in DIMENSIONS.items()]
    out += ["", "A seed *reproduces* a mark under the tolerance the claims report uses for it "
            "(5% on rewards, ±10 samples on \"after about k samples\", the exact cycle and "
            "step); each table ranks the variants by the share of seeds that reproduce the mark "
            "(95% Clopper-Pearson interval), then by the distance of their median to the published "
            "value (for a cycle: the median distance, in m, of the steady positions to the "
            "published set).", "", "## The marks", ""]
    for mark in MARKS:
        scores = results.get(mark.key, [])
        out += [f"### {mark.text}", ""]
        if not scores:
            out += ["No runs.", ""]
            continue
        rows = scores[:top]
        text_rows = [s for s in scores if s.variant == TEXT and s not in rows]
        unit = f" ({mark.unit})" if mark.unit else ""
        extra = f" seeds: {mark.part[0]} |" if mark.part else ""
        out += [f"| rank | variant | seeds reproducing | median{unit} | distance to "
                f"{'> ' if mark.at_least else ''}{mark.published:g} |{extra}",
                "|---|---|---|---|---|" + ("---|" if mark.part else "")]
        for s in rows + text_rows:
            rank = scores.index(s) + 1
            tail = f" {_pct(s.part)} |" if mark.part else ""
            out.append(f"| {rank} | {_label(s)} | {_pct(s.share)} [{pct_end(s.ci[0])}, "
                       f"{pct_end(s.ci[1])}] | {_num(s.median)} | {_num(s.distance)} |{tail}")
        if mark.part:
            best = max(scores, key=lambda s: (s.part, -s.distance))
            out += ["", f"Most often {mark.part[0]}: {_label(best)}, {_pct(best.part)} of its "
                    "seeds."]
        out.append("")
    table = per_variant(results)
    counts = sorted(((sum(sc.share >= hold for sc in marks.values()), v, i)
                     for (v, i), marks in table.items()), key=lambda c: (-c[0], c[1], c[2]))
    out += ["## Variants by marks reproduced", "",
            f"The variants that reproduce the most marks, each on at least {_pct(hold)} of its "
            "seeds:", "", "| variant | marks reproduced | which |", "|---|---|---|"]
    for n, v, i in counts[:top * 2]:
        which = [m.key for m in MARKS if table[(v, i)].get(m.key) is not None
                 and table[(v, i)][m.key].share >= hold]
        out.append(f"| {v} (`{i}`) | {n} of {len(MARKS)} | {', '.join(which) or '–'} |")
    out += ["", "## Conclusion", "", *[line + "\n" for line in conclusion(results, hold)]]
    return "\n".join(out).rstrip() + "\n"


def load_results(store_path, study=STUDY_NAME, seeds: range | None = None):
    """A forensics study (default: the shipped one) and its scores: ``(spec, scores, runs)``.

    ``scores`` is :func:`evaluate`'s ``{mark key: [Score, ...]}``; ``runs`` the number of
    stored runs read.
    """
    from cartpos.study.results import load_cells
    from cartpos.study.spec import Study, load_study
    from cartpos.study.store import open_reader

    spec = study if isinstance(study, Study) else load_study(study, seeds)
    reader = open_reader(store_path)
    try:
        cells = load_cells(spec, reader, ("sample1_lengths", "sample1_exits"))
    finally:
        reader.close()
    n = sum(len(r) for r in cells.values())
    return spec, evaluate(spec, cells), n
