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
shipped; a test checks that the file is exactly this declaration. An arm whose config equals an
earlier arm's (for R2, "dt 0.1 s for every reward" is the text) is not run twice
(:func:`same_config_aliases`). The hypotheses no config field can express are
:func:`not_searched`, each with the reason.

Distinct variants
-----------------
Some declared variants train the very runs of another: under ``paper-code`` with alpha = -1
every position is a whole multiple of the step, so rounding the state to 0.1 m or 1 m changes
nothing. :func:`distinct_variants` merges the variants whose stored runs are the same on every
seed (:func:`cell_fingerprint`: every metric, the learning curve, sample 1's rounds and the
validation trajectory with its voltages) into one entry named by all its spellings, and the
page counts the distinct ones.

Marks
-----
:data:`MARKS` are the paper's published observations of its agents (with the telling ones:
each cycle's voltages and R3's first step, 4 V to 40 m/s), each a per-seed statement
with the tolerance the claims report uses for it (:mod:`cartpos.report.claims`: 5% on rewards,
+-10 samples on "after about k samples", the claims' cycle and step tests), and a per-seed
quantity whose median is compared with the published value; a mark whose value presupposes a
situation (a total: training complete) counts a seed only in it (:attr:`Mark.context`).
:func:`evaluate` gives, for every variant and mark, the share of seeds that reproduce it (with
its Clopper-Pearson interval, :func:`cartpos.analysis.stats.binomial_share` of the per-seed 0/1:
0 of 200 seeds bounds the share below 1.8%, not at 0) and the distance of the median to the
published value. The marks the
text's own reading already reproduces (:func:`already_reproduced`) are shown apart and count
toward no variant's match.

Claims
------
:data:`CLAIM_MARKS` ties each claim of the claims report about the published agents to its
marks; a variant holds a claim on a seed only where all of them hold on that seed
(:func:`claim_score`), and :func:`claim_lines` names, per claim, the variant that holds it most
often beside the text's own share.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cartpos.analysis.stats import CONFIDENCE, binomial_share, fraction_holding
from cartpos.learn.train_config import VARIANT_DEFAULTS, TrainConfig
from cartpos.report.claims import (
    HOLD_FRACTION,
    PARTLY_FRACTION,
    REWARD_REL_TOL,
    SAMPLES_TOL,
    paper,
)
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

RANGE_ACTIONS = tuple(float(v) for v in range(-5, 5))
"""The action set ``range(-5, 5)`` gives: -5 .. 4 V, without +5 V."""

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
    "actions": (("no 0 V action", {"voltages": NO_ZERO}),
                ("actions -5 .. 4 V, as range(-5, 5) gives", {"voltages": RANGE_ACTIONS})),
    "bounds": (("bounds checked before the reward", {"bounds_check": "before"}),),
    "observation": (("state with the velocity", {"observation": "position-velocity"}),),
    "dt": (("dt 0.1 s for every reward", {"dt": 0.1}),),
    "rates": (("lr and gamma swapped", {"lr": 0.9, "gamma": 0.05}),),
}
"""Each open detail of the implementation and its alternatives to the text's reading."""


def not_searched() -> tuple[tuple[str, str], ...]:
    """The hypotheses checked by hand that no :class:`TrainConfig` field can express, and why.

    The reasons name the fields' allowed values as the code defines them.
    """
    from cartpos.core.keying import OBSERVATIONS
    from cartpos.core.schedules import SCHEDULES
    from cartpos.learn.train_config import VARIANT_CHOICES

    def opts(values) -> str:
        return ", ".join(f"`{v}`" for v in values)

    return (
        ("the state (step, x)", f"`observation` is one of {opts(OBSERVATIONS)}: none keys the "
         "Q-table by the step"),
        ("argmax and max over the tried actions only", f"`ties` is one of "
         f"{opts(VARIANT_CHOICES['ties'])}: every choice takes the argmax over all actions"),
        ("equation 5 coded literally (epsilon 0 at exactly 0.3 and 0.7 n_train)", f"`schedule` "
         f"is one of {opts(SCHEDULES)}: `lin` is the continuous reading"),
        ("the round ending at r", "a round ends only off the track or after `steps`; no field "
         "ends it at the target"),
    )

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
        return TrainConfig(integrator=integrator, **{**base, **dict(self.fields)}, seed=seeds)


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


def searched_arms() -> list[tuple[str, str, Variant]]:
    """``(run, integrator, variant)`` of every arm the search declares, in the file's order.

    The text and every variant for each run under :data:`INTEGRATOR`; the text and the single
    alternatives also under :data:`CONTRAST`.
    """
    out = []
    for variant in declared_variants():
        for integ in (INTEGRATOR, CONTRAST):
            if integ == CONTRAST and variant.size > 1:
                continue
            out += [(run, integ, variant) for run in RUNS]
    return out


def same_config_aliases() -> dict[tuple[str, str, str], str]:
    """Arms whose config equals an earlier arm's: ``{(run, integrator, label): earlier label}``.

    Such a variant trains the very same runs as the earlier one (for R2, whose dt is already
    0.1 s, "dt 0.1 s for every reward" is the text again), so the study file runs only the
    earlier arm and the later one is scored from it.
    """
    first: dict[tuple[str, str, str], str] = {}
    out = {}
    for run, integ, variant in searched_arms():
        key = (run, integ, variant.config(run, integ).record_id())
        if key in first:
            out[(run, integ, variant.label)] = first[key]
        else:
            first[key] = variant.label
    return out


def study_toml() -> str:
    """The text of ``studies/forensics.toml``: the declared search as a study file."""
    lines = [
        "# Forensics (issues 22, 31): which implementation of the described algorithm gives the",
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
    aliases = same_config_aliases()
    for run, integ, variant in searched_arms():
        if (run, integ, variant.label) in aliases:
            continue  # the same config as an earlier arm: scored from that arm's runs
        lines += ["[[arm]]", f'name = "{arm_name(run, integ, variant)}"',
                  f'integrator = "{integ}"']
        fields = {**RUNS[run], **dict(variant.fields)}  # a variant may set dt
        lines += [f"{k} = {_toml_value(v)}" for k, v in fields.items()]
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
    part : (str, callable) or None
        A weaker statement of the same meaning, shown beside it: ``(label, holds)`` (for a
        cycle: from any step).
    context : callable or None
        ``context(per_seed, metrics) -> bool array``: what the published value presupposes. A
        seed reproduces the mark only where it holds too (:meth:`reproduced`), so that a value
        met by chance, in another situation, does not count (a total the paper gives "then",
        after training completes, met by an agent whose training never converged).
    context_text : str
        What :attr:`context` says, for the page.
    loose_text : str
        The label of the share without :attr:`context`, shown beside the share with it.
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
    context: Callable | None = None
    context_text: str = ""
    loose_text: str = ""

    def reproduced(self, per_seed: dict, metrics: list[dict]) -> np.ndarray:
        """Per seed: :attr:`holds`, where :attr:`context` holds as well (bool array)."""
        ok = np.asarray(self.holds(per_seed, metrics), dtype=bool)
        if self.context is not None:
            ok = ok & np.asarray(self.context(per_seed, metrics), dtype=bool)
        return ok

    @property
    def aside(self) -> tuple[str, Callable] | None:
        """The share shown beside the mark's: :attr:`part`, or :attr:`holds` without context."""
        if self.part is not None:
            return self.part
        if self.context is not None:
            return self.loose_text, self.holds
        return None


def _about(values, target: float, tol: float) -> np.ndarray:
    return np.abs(np.asarray(values, dtype=float) - target) <= tol + 1e-9


def _converged(p, m) -> np.ndarray:
    return np.asarray(p["converged"]) > 0


def _total(run: str, key: str) -> Mark:
    """A published total: the level training reaches and keeps, so only on converged seeds.

    The paper gives each total once training is complete (R1 "then", after about 70 samples;
    R2 and R3 "after about k samples every trajectory has"), so a validation total within 5%
    of it counts only on a seed whose training converged (:func:`_converged`).
    """
    ref = float(paper(key))
    return Mark(f"{run}-total", run, f"{run}: total reward {ref:g} per trajectory", ref, "",
                lambda p, m: _about(p["total_reward"], ref, abs(ref) * REWARD_REL_TOL),
                lambda p, m: p["total_reward"], context=_converged,
                context_text="the seed's training converged: the paper gives the total once "
                "training is complete, so a total met by an agent still learning is chance",
                loose_text="the total, converged or not")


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


def first_voltage(run: str = "R3") -> float:
    """The voltage whose first ``paper-code`` step from rest gives the published velocity (V).

    The paper states the velocity after the first step (``R3_v1``, m/s); under ``paper-code``
    at the run's dt one voltage of the paper's action set gives it (40 m/s: 4 V).
    """
    from cartpos.core.dynamics import CartParams, step
    from cartpos.learn.train_config import voltage_grid

    v1 = float(paper(f"{run}_v1"))
    params = CartParams(dt=RUNS[run]["dt"])
    hits = [V for V in voltage_grid() if abs(step((0.0, 0.0), V, params, INTEGRATOR)[1] - v1)
            <= 1e-9 * abs(v1)]
    return hits[0] if hits else math.nan


def _first_step(run: str = "R3") -> Mark:
    v1 = float(paper(f"{run}_v1"))
    volt = first_voltage(run)

    def first(p):
        return np.array([float(v[0]) if len(v) else math.nan for v in p["greedy_voltages"]])

    def holds(p, m):
        return (first(p) == volt) & _about(p["v1"], v1, 1e-9 * abs(v1))

    return Mark(f"{run}-first", run, f"{run}: first step at {volt:g} V, to {v1:g} m/s", volt, "V",
                holds, lambda p, m: first(p),
                part=(f"{v1:g} m/s after the first step", lambda p, m: _about(p["v1"], v1,
                                                                            1e-9 * abs(v1))))


def _steady_voltages(p, m) -> list:
    """Per seed, the voltages applied from the steady cycle's start on (None: no cycle)."""
    out = []
    for i, x in enumerate(m):
        if not p["has_steady"][i] > 0 or x.get("steady_positions") is None:
            out.append(None)
            continue
        out.append(np.asarray(p["greedy_voltages"][i], dtype=float)[int(p["steady_start"][i]):])
    return out


def _cycle_voltages(run: str) -> Mark:
    volts = tuple(paper(f"{run}_cycle_voltages"))

    def holds(p, m):
        return np.array([v is not None and v.size > 0 and same_set(v, volts)
                         for v in _steady_voltages(p, m)], dtype=bool)

    def quantity(p, m):  # the cycle's voltages' distance to the published set (V; none: inf)
        return np.array([_set_distance(v if v is not None and v.size else None, volts)
                         for v in _steady_voltages(p, m)])

    return Mark(f"{run}-cycle-V", run, f"{run}: the steady cycle's voltages "
                f"{{{', '.join(f'{v:g}' for v in volts)}}}", 0.0, "V", holds, quantity)


MARKS: tuple[Mark, ...] = (
    _total("R1", "R1_total_reward"), _cycle("R1"), _cycle_voltages("R1"),
    _total("R2", "R2_final_reward"), _cycle("R2"), _cycle_voltages("R2"),
    _total("R3", "R3_final_reward"), _r3_at_r(), _first_step("R3"),
    _exits("R1"), _exits("R2"), _exits("R3"),
    _trained("R1"), _trained("R2"), _trained("R3"),
)
"""The published marks: the issue's first, then the telling ones (each cycle's voltages, R3's
first step)."""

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
    """How one distinct variant fares on one mark under one integrator.

    ``variant`` is its label: its spellings (:attr:`spellings`, the declared variants that
    train the same runs) joined by " = "; ``size`` the fewest alternatives a spelling combines;
    ``k`` of ``n`` seeds reproduce the mark: ``hits[i]`` says whether seed ``seeds[i]`` does.
    """

    variant: str
    integrator: str
    share: float
    ci: tuple[float, float]
    median: float
    distance: float
    n: int
    part: float = math.nan
    spellings: tuple[str, ...] = ()
    size: int = 0
    k: int = 0
    seeds: tuple[int, ...] = ()
    hits: tuple[bool, ...] = ()


RANK_FLOOR = PARTLY_FRACTION
"""Shares below it rank as none (the claims' "partly" fraction, 10%): one seed in 200 is not a
reason to rank a variant above one whose median lies nearer the published value."""


def rank_key(s: Score) -> tuple:
    """How scores rank: by share from :data:`RANK_FLOOR` up (below it, as 0), then by distance.

    Then by how few alternatives the variant combines, then by name, so the order is total.
    """
    share = s.share if s.share >= RANK_FLOOR else 0.0
    return (-share, s.distance, s.size, s.variant, s.integrator)


def most_often(scores: list[Score]) -> Score:
    """The score whose :attr:`Mark.aside` holds on the most seeds (ties: nearer, fewer)."""
    return max(scores, key=lambda x: (x.part, -x.distance, -x.size))


def score(mark: Mark, per_seed: dict, metrics: list[dict], variant: str, integ: str,
          seeds=None) -> Score:
    """Share of seeds reproducing ``mark``, its interval, the median and its distance.

    ``seeds`` are the seeds of the entries of ``per_seed`` (default ``0, 1, ...``).
    """
    ok = mark.reproduced(per_seed, metrics)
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
    if mark.aside is not None:
        part = fraction_holding(np.asarray(mark.aside[1](per_seed, metrics), dtype=bool))
    seeds = tuple(int(x) for x in (range(ok.size) if seeds is None else seeds))
    return Score(variant, integ, share, ci, med, dist, int(ok.size), part,
                 spellings=(variant,), k=int(ok.sum()), seeds=seeds,
                 hits=tuple(bool(x) for x in ok))


FINGERPRINT_ARRAYS: tuple[str, ...] = ("learning_curve", "greedy_positions", "greedy_voltages",
                                       "sample1_lengths", "sample1_exits")
"""The stored arrays two variants must share, with the seeds and every metric, to be merged."""

ARRAYS: tuple[str, ...] = FINGERPRINT_ARRAYS
"""The arrays :func:`load_results` reads: the marks' and the fingerprint's."""


def cell_fingerprint(runs) -> str:
    """A digest of one cell's stored runs: seeds, every metric, :data:`FINGERPRINT_ARRAYS`.

    Two cells with the same digest trained the same runs on these seeds as far as the store
    records them (the Q-tables themselves are not stored; the learning curve, sample 1's rounds
    and the validation trajectory with its voltages are what they decide).
    """
    h = hashlib.sha256(np.asarray(runs.seeds, dtype=np.int64).tobytes())
    for m in runs.metrics:
        h.update(json.dumps(m, sort_keys=True, default=str).encode())
    for name in FINGERPRINT_ARRAYS:
        for arr in runs.arrays.get(name, ()):
            a = np.ascontiguousarray(arr)
            h.update(f"{name}|{a.dtype}|{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def distinct_variants(spec, cells) -> dict[tuple[str, tuple[str, ...]], dict[str, object]]:
    """The distinct variants of a forensics study: ``{(integrator, spellings): {run: runs}}``.

    Declared variants (under one integrator) whose cells hold the same runs for every run R1-R3
    (:func:`cell_fingerprint`; or the same config, :func:`same_config_aliases`) are one
    distinct variant, named by all its spellings in the order of the declaration (the text and
    the fewest alternatives first).
    """
    by_arm: dict[tuple[str, str, str], object] = {}
    order: list[tuple[str, str]] = []
    for cell in spec.cells:
        runs = cells[cell.config_id]
        if len(runs) == 0:
            continue
        run, integ, label = parse_arm(cell.name)
        by_arm[(run, integ, label)] = runs
        if (integ, label) not in order:
            order.append((integ, label))
    for (run, integ, label), earlier in same_config_aliases().items():
        if (integ, label) in order and (run, integ, earlier) in by_arm:
            by_arm[(run, integ, label)] = by_arm[(run, integ, earlier)]
    rank = {(i, v.label): j for j, (_, i, v) in enumerate(searched_arms())}
    order.sort(key=lambda o: rank.get(o, len(rank)))
    digest: dict[int, str] = {}
    groups: dict[tuple, list[str]] = {}
    members: dict[tuple, dict[str, object]] = {}
    for integ, label in order:
        runs_of = {run: by_arm[(run, integ, label)] for run in RUNS if (run, integ, label)
                   in by_arm}
        key = (integ, tuple(sorted((run, digest.setdefault(id(r), cell_fingerprint(r)))
                                   for run, r in runs_of.items())))
        groups.setdefault(key, []).append(label)
        members.setdefault(key, runs_of)
    return {(key[0], tuple(labels)): members[key] for key, labels in groups.items()}


def evaluate(spec, cells) -> dict[str, list[Score]]:
    """Every distinct variant's :class:`Score` on every mark: ``{mark key: scores}``, best first.

    ``spec`` is the study (:func:`cartpos.study.spec.load_study` of the forensics file) and
    ``cells`` its stored runs (:meth:`cartpos.study.results.StudyResults.cells` with
    :data:`ARRAYS`).
    Declared variants that train the same runs are scored once (:func:`distinct_variants`).
    Ranked by :func:`rank_key`: by share of seeds (descending; a share below
    :data:`RANK_FLOOR` as none), then by distance of the median (ascending), then by how few
    alternatives the variant combines.
    """
    sizes = {v.label: v.size for v in declared_variants()}
    out: dict[str, list[Score]] = {m.key: [] for m in MARKS}
    for (integ, spellings), runs_of in distinct_variants(spec, cells).items():
        label = " = ".join(spellings)
        for run, runs in runs_of.items():
            p = per_seed_metrics(runs)
            p["greedy_voltages"] = runs.arrays.get("greedy_voltages", [])
            for mark in MARKS:
                if mark.run != run:
                    continue
                sc = score(mark, p, runs.metrics, label, integ, runs.seeds)
                sc.spellings = spellings
                sc.size = min(sizes.get(x, 9) for x in spellings)
                out[mark.key].append(sc)
    for scores in out.values():
        scores.sort(key=rank_key)
    return {k: v for k, v in out.items() if v}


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
    ("the state's observation (`observation`)", "the position only",
     "\"the state s refers to the position x of the cart\""),
    ("the time step (`dt`)", ", ".join(f"{r} {c['dt']:g} s" for r, c in RUNS.items()),
     "the text gives R2 a smaller dt \"because it leads to better results\""),
    ("learning rate and discount (`lr`, `gamma`)",
     f"lr {TrainConfig.lr:g}, gamma {TrainConfig.gamma:g}",
     "the text's zeta and gamma, in the order it names them"),
)
"""What cartpos does today for each open detail, and why that is the reading of the text."""


def _pct(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{100 * x:.0f}%"


def share_text(s: Score) -> str:
    """A share with its Clopper-Pearson interval: "0% (at most 1.8%)", "0.5% [0.0%, 2.8%]"."""
    if s.n == 0 or not math.isfinite(s.share):
        return "–"
    if s.k == 0:
        return f"0% (at most {pct_end(s.ci[1])})"
    if s.k == s.n:
        return f"100% (at least {pct_end(s.ci[0])})"
    return f"{pct_end(s.share)} [{pct_end(s.ci[0])}, {pct_end(s.ci[1])}]"


def _num(x: float) -> str:
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    return f"{x:.4g}"


def _label(s: Score) -> str:
    return f"{s.variant} (`{s.integrator}`)"


def is_text(s: Score) -> bool:
    """Whether ``s`` is the text's own reading under :data:`INTEGRATOR` (or runs the same)."""
    return TEXT in s.spellings and s.integrator == INTEGRATOR


def per_variant(results: dict[str, list[Score]]) -> dict[tuple[str, str], dict[str, Score]]:
    """``{(variant, integrator): {mark key: Score}}``."""
    out: dict[tuple[str, str], dict[str, Score]] = {}
    for key, scores in results.items():
        for s in scores:
            out.setdefault((s.variant, s.integrator), {})[key] = s
    return out


def text_scores(results: dict[str, list[Score]]) -> dict[str, Score]:
    """The text's own :class:`Score` on each mark, under :data:`INTEGRATOR`."""
    return {k: s for k, sc in results.items() for s in sc if is_text(s)}


def already_reproduced(results: dict[str, list[Score]], hold: float) -> list[str]:
    """The marks the text's own reading reproduces on at least ``hold`` of its seeds.

    They tell no implementation from another: they are shown apart and count toward no
    variant's match.
    """
    text = text_scores(results)
    return [m.key for m in MARKS if m.key in text and text[m.key].share >= hold]


def claim_score(marks: list[Score]) -> Score:
    """One variant's :class:`Score` on a claim: the seeds on which all of ``marks`` hold at once.

    A claim's marks speak of one seed's agents (the cycle *and* its total; the three runs'
    sample-1 exits), so a seed holds the claim only when every mark holds on it, as in the
    claims report: two marks met on different seeds meet no claim. ``distance`` is the sum of
    the marks' distances; ``median`` is not defined (NaN).
    """
    first = marks[0]
    common = set(first.seeds).intersection(*(s.seeds for s in marks[1:]))
    seeds = tuple(x for x in first.seeds if x in common)
    hits = [dict(zip(s.seeds, s.hits, strict=True)) for s in marks]
    ok = np.array([all(h[x] for h in hits) for x in seeds], dtype=bool)
    e = binomial_share(ok)
    ci = (math.nan, math.nan) if e.value is None else (e.low, e.high)
    return Score(first.variant, first.integrator, fraction_holding(ok), ci, math.nan,
                 sum(s.distance for s in marks), int(ok.size), spellings=first.spellings,
                 size=first.size, k=int(ok.sum()), seeds=seeds,
                 hits=tuple(bool(x) for x in ok))


def claim_scores(results: dict[str, list[Score]]) -> dict[int, list[Score]]:
    """Every variant's :func:`claim_score` on each claim of :data:`CLAIM_MARKS`, best first.

    Ranked as the marks are (:func:`rank_key`), by the total distance after the share. A
    variant missing one of the claim's marks is left out.
    """
    table = per_variant(results)
    out: dict[int, list[Score]] = {}
    for cid, keys in CLAIM_MARKS.items():
        scores = [claim_score([marks[k] for k in keys]) for marks in table.values()
                  if all(k in marks for k in keys)]
        scores.sort(key=rank_key)
        out[cid] = scores
    return out


def claim_lines(results: dict[str, list[Score]], partly: float, source: str = "",
                hold: float = HOLD_FRACTION) -> dict[int, str]:
    """One line per claim about the published agents: its best-matching variant, if any.

    A variant matches when it reproduces the claim on at least ``partly`` of the seeds (the
    claims' "partly" fraction), every mark of the claim on the same seed
    (:func:`claim_score`). Each line gives the text's own share beside it and ``source`` (the
    forensics store, its seeds and commit), which is not the claims' run. A claim the text
    already reproduces on ``hold`` of its seeds says so: no variant is credited with it.
    """
    src = f"; {source}" if source else ""
    out = {}
    for cid, scores in claim_scores(results).items():
        s = scores[0] if scores else None
        own = next((x for x in scores if is_text(x)), None)
        own_text = (f"the text's own reading under `{INTEGRATOR}` gives {share_text(own)}"
                    if own is not None else f"the text's own reading under `{INTEGRATOR}` "
                    "was not run")
        head = f"Best-matching implementation variant ([forensics](forensics.md){src})"
        if own is not None and own.share >= hold:
            alt = "" if s is None or is_text(s) else f" (the best alternative, {_label(s)}: " \
                f"{share_text(s)})"
            out[cid] = (f"{head}: the text's own reading under `{INTEGRATOR}` already "
                        f"reproduces it, on {share_text(own)} of the seeds, so it tells no "
                        f"implementation from another{alt}.")
        elif s is not None and s.share >= partly and is_text(s):
            out[cid] = (f"{head}: the text's own reading ({_label(s)}), on {share_text(s)} of "
                        "the seeds; no alternative does better.")
        elif s is not None and s.share >= partly:
            out[cid] = (f"{head}: {_label(s)}, reproducing it on {share_text(s)} of the seeds; "
                        f"{own_text}.")
        else:
            best = (f"best: {share_text(max(scores, key=lambda x: x.share))}" if scores
                    else "no runs")
            out[cid] = (f"{head}: none of the declared search reproduces it on {_pct(partly)} "
                        f"of the seeds ({best}); {own_text}.")
        weaker = _weaker(results, CLAIM_MARKS[cid])
        if weaker:
            out[cid] = out[cid][:-1] + "; the weaker statement: " + weaker + "."
    return out


def _weaker(results: dict[str, list[Score]], keys) -> str:
    """The weaker statements of marks ``keys`` (:attr:`Mark.part`): who holds them most often.

    A statement no seed holds is left out (it names no variant).
    """
    out = []
    for mark in MARKS:
        sc = results.get(mark.key) or []
        if mark.key not in keys or mark.part is None or not sc:
            continue
        best = most_often(sc)
        if not best.part > 0:
            continue
        out.append(f"{mark.part[0]} on {pct_end(best.part)} of the seeds of {_label(best)}")
    return "; ".join(out)


def search_size(results: dict[str, list[Score]]) -> tuple[int, int]:
    """``(distinct, declared)``: the alternatives and pairs under :data:`INTEGRATOR`.

    Distinct: the entries of the search that train runs of their own, not the text's; declared:
    the spellings they merge, the text's own aliases included.
    """
    entries = {vi: sc for vi, sc in per_variant(results).items() if vi[1] == INTEGRATOR}
    spell = {vi: next(iter(m.values())).spellings for vi, m in entries.items()}
    distinct = sum(TEXT not in sp for sp in spell.values())
    declared = sum(len(sp) - (TEXT in sp) for sp in spell.values())
    return distinct, declared


def _leaders(results: dict[str, list[Score]], hold: float,
             done: set[str]) -> tuple[int, list[tuple[str, str]]]:
    """The most marks outside ``done`` any variant reproduces on ``hold``, and who does."""
    counts = {vi: sum(s.share >= hold for k, s in marks.items() if k not in done)
              for vi, marks in per_variant(results).items()}
    top = max(counts.values()) if counts else 0
    return top, sorted(vi for vi, c in counts.items() if c == top)


def _done_line(done: set[str], names: dict[str, str], n_marks: int, hold: float) -> str:
    """The conclusion's sentence on the marks the text already reproduces."""
    return (f"The text's own reading under `{INTEGRATOR}` already reproduces "
            f"{len(done)} of the {len(MARKS)} marks on at least {_pct(hold)} of its "
            "seeds (" + "; ".join(names[k] for k in sorted(done, key=list(names).index))
            + f"): they tell no implementation from another and count below for none. "
            f"{n_marks} marks remain.")


def _verdict_line(results: dict[str, list[Score]], hold: float, done: set[str],
                  n_marks: int) -> str:
    """The conclusion's bold sentence: found, none at all, or the best partial match."""
    top, leaders = _leaders(results, hold, done)
    distinct, declared = search_size(results)
    if n_marks and top == n_marks:
        return (f"**Found.** {len(leaders)} of the variants reproduce every one of the "
                f"{n_marks} remaining marks on at least {_pct(hold)} of their seeds: "
                + "; ".join(f"{v} (`{i}`)" for v, i in leaders) + ".")
    if top == 0:
        return (f"**None of these {distinct} distinct alternatives and pairs** (of "
                f"{declared} declared under `{INTEGRATOR}`; the others train the same runs "
                f"as one of them) reproduces any of the {n_marks} remaining marks on "
                f"{_pct(hold)} of its seeds.")
    lead = "; ".join(f"{v} (`{i}`)" for v, i in leaders[:5])
    more = f" and {len(leaders) - 5} more" if len(leaders) > 5 else ""
    return (f"**None of these {distinct} distinct alternatives and pairs** (of {declared} "
            f"declared under `{INTEGRATOR}`) reproduces all {n_marks} remaining marks on "
            f"{_pct(hold)} of its seeds; the best reproduce {top} of {n_marks}: {lead}{more}.")


def _partial_line(results: dict[str, list[Score]]) -> str | None:
    """The conclusion's sentence on the weaker statements (:attr:`Mark.part`), if any."""
    partial = []
    for mark in MARKS:
        sc = results.get(mark.key) or []
        if mark.part is None or not sc:
            continue
        best = most_often(sc)
        partial.append(f"{mark.part[0]} ({mark.text}): {_pct(best.part)} of the seeds of "
                       f"{_label(best)}" if best.part > 0 else
                       f"{mark.part[0]} ({mark.text}): no seed of any variant")
    if not partial:
        return None
    return "The weaker statements: " + "; ".join(partial) + "."


def conclusion(results: dict[str, list[Score]], hold: float) -> list[str]:
    """What was found, plainly, counting only the marks the text does not already reproduce."""
    done = set(already_reproduced(results, hold))
    n_marks = sum(m.key not in done for m in MARKS)
    top, _ = _leaders(results, hold, done)
    names = {m.key: m.text for m in MARKS}
    never = [names[k] for k, sc in results.items() if all(s.k == 0 for s in sc)]
    some = [names[k] for k, sc in results.items() if k not in done and sc and sc[0].share >= hold]
    distinct, _ = search_size(results)
    lines = [_done_line(done, names, n_marks, hold)] if done else []
    lines.append(_verdict_line(results, hold, done, n_marks))
    lines.append(f"Remaining marks that some variant reproduces on at least {_pct(hold)} of its "
                 f"seeds ({len(some)} of {n_marks}): " + ("; ".join(some) or "none") + ".")
    lines.append(f"Marks that no seed of any variant reproduces ({len(never)} of {len(MARKS)}): "
                 + ("; ".join(never) or "none") + ".")
    partial = _partial_line(results)
    if partial is not None:
        lines.append(partial)
    if top < n_marks:
        lines.append(
            f"So none of these {distinct} distinct alternatives and pairs turns the described "
            "algorithm into the published agents: in this search the published figures are not "
            "what training typically gives under any of these readings. Either they show rare "
            "seeds (each share's upper bound above bounds how rare), or the published code "
            "differs from the text in more than two of these details at once, or in a detail "
            "outside this search (below).")
    return lines


def tolerance_sentence() -> str:
    """How a seed reproduces a mark, built from the claims' constants."""
    from cartpos.report.paper_study import STEADY_TOL

    return (f"A seed *reproduces* a mark under the tolerance the claims report uses for it "
            f"({100 * REWARD_REL_TOL:g}% on rewards, ±{SAMPLES_TOL:g} samples on \"after about "
            f"k samples\", the exact cycle, its voltages and the step, each position or voltage "
            f"within {STEADY_TOL:g} m or V); each table ranks the distinct variants by the "
            f"share of seeds that reproduce the mark (with its {100 * CONFIDENCE:g}% "
            "Clopper-Pearson interval: 0 of n seeds "
            "bounds the share from above, never at 0), then by the distance of their median to "
            "the published value (for a cycle or its voltages: the Hausdorff distance, in m or "
            f"V, of the steady set to the published set); a share below {_pct(RANK_FLOOR)} (the "
            "claims' \"partly\") ranks as none, so that one seed in 200 does not rank a variant "
            "above one whose median lies nearer.")


def _intro(note: str) -> list[str]:
    """The page's title, provenance ``note``, question and the table of today's readings."""
    out = ["# Forensics: which implementation gives the published agents?", "", note, "",
           "Under `paper-code`, agents that follow the paper's text reach the optimum, not the "
           "behaviour the paper publishes. Which detail of the implementation, left unstated, "
           "gives the published agents? Each detail is a run setting of `TrainConfig` "
           "(documented in `cartpos.learn.qlearning`), implemented in both engines to the bit.",
           "", "## What cartpos does today, and why", "",
           "| detail | cartpos (the default) | why it is the reading of the text |",
           "|---|---|---|"]
    return out + [f"| {d} | {v} | {w} |" for d, v, w in READINGS]


def _search_section() -> list[str]:
    """"The declared search": its size and every detail's alternatives."""
    variants = declared_variants()
    n_pairs = sum(v.size == 2 for v in variants)
    n_single = sum(v.size == 1 for v in variants)
    out = ["", "## The declared search", "",
           f"Fixed before any run (`studies/forensics.toml`, from "
           f"`cartpos.report.forensics.DIMENSIONS`): the text, {n_single} single alternatives "
           f"and {n_pairs} pairs of alternatives from two different details, "
           f"{len(variants)} variants in all, each for R1 (dt 0.2 s), R2 (dt 0.1 s) and R3 "
           f"(dt 0.2 s) under `{INTEGRATOR}`; the text and the single alternatives also under "
           f"`{CONTRAST}`. No continuous parameter is tuned to the paper's numbers.", "",
           "| detail | alternatives |", "|---|---|"]
    return out + [f"| {dim} | " + "; ".join(label for label, _ in alts) + " |"
                  for dim, alts in DIMENSIONS.items()]


def _distinct_section(results: dict[str, list[Score]]) -> list[str]:
    """"Distinct variants": how many, and the table of the merged entries' spellings."""
    distinct, declared = search_size(results)
    merged = sorted({(v, i) for (v, i), m in per_variant(results).items()
                     if len(next(iter(m.values())).spellings) > 1})
    out = ["", "### Distinct variants", "",
           f"Of the {declared} alternatives and pairs run under `{INTEGRATOR}` here, "
           f"{distinct} are distinct; "
           + (f"{declared - distinct} of them train" if declared > distinct else
              "none of them trains")
           + " the same runs as the text or as another of them on every seed (the same "
           "config, or the same stored metrics, learning curves, sample-1 rounds and "
           "validation trajectory with its voltages). Each such group, under either "
           "integrator, is one entry below, named by all its spellings joined by \" = \"."]
    if merged:
        out += ["", "| entry | spellings |", "|---|---|"]
        out += [f"| {v.split(' = ')[0]} (`{i}`) | {len(v.split(' = '))}: {v} |"
                for v, i in merged]
    return out


def _not_searched_section() -> list[str]:
    """"Not searched": the hypotheses no config field expresses, with the reason."""
    out = ["", "### Not searched", "",
           "Hypotheses that no `TrainConfig` field can express, so this search cannot run "
           "them:", "", "| hypothesis | why no field expresses it |", "|---|---|"]
    return out + [f"| {h} | {why} |" for h, why in not_searched()]


def _mark_section(mark: Mark, scores: list[Score], text: Score | None, top: int) -> list[str]:
    """One mark's heading and table: the ``top`` variants, then the text's own rows.

    ``text`` is the text's own score when the mark is one it already reproduces (said first).
    """
    out = [f"### {mark.text}", ""]
    if not scores:
        return [*out, "No runs.", ""]
    if text is not None:
        out += [f"The text's own reading: {share_text(text)} of its seeds.", ""]
    rows = scores[:top]
    text_rows = [s for s in scores if TEXT in s.spellings and s not in rows]
    unit = f" ({mark.unit})" if mark.unit else ""
    aside = mark.aside
    extra = f" seeds: {aside[0]} |" if aside else ""
    out += [f"| rank | variant | seeds reproducing | median{unit} | distance to "
            f"{'> ' if mark.at_least else ''}{mark.published:g} |{extra}",
            "|---|---|---|---|---|" + ("---|" if aside else "")]
    for s in rows + text_rows:
        rank = scores.index(s) + 1
        tail = f" {pct_end(s.part)} |" if aside else ""
        out.append(f"| {rank} | {_label(s)} | {share_text(s)} | {_num(s.median)} | "
                   f"{_num(s.distance)} |{tail}")
    if mark.context is not None:
        out += ["", f"A seed reproduces it only where {mark.context_text}; the last column "
                f"({mark.loose_text}) counts it without that."]
    if mark.part:
        best = most_often(scores)
        out += ["", f"Most often {mark.part[0]}: {_label(best)}, {pct_end(best.part)} of its "
                "seeds." if best.part > 0 else f"No seed of any variant: {mark.part[0]}."]
    return [*out, ""]


def _marks_sections(results: dict[str, list[Score]], hold: float, top: int) -> list[str]:
    """"The marks", the telling ones first, then those the text already reproduces apart."""
    done = already_reproduced(results, hold)
    text = text_scores(results)
    out = ["", tolerance_sentence(), "", "## The marks", ""]
    marks_order = [m for m in MARKS if m.key not in done] + [m for m in MARKS if m.key in done]
    shown_apart = False
    for mark in marks_order:
        if mark.key in done and not shown_apart:
            out += ["## Marks the text already reproduces", "",
                    f"The text's own reading under `{INTEGRATOR}` reproduces these on at least "
                    f"{_pct(hold)} of its seeds: they tell no implementation from another and "
                    "count toward no variant's match.", ""]
            shown_apart = True
        out += _mark_section(mark, results.get(mark.key, []),
                             text[mark.key] if mark.key in done else None, top)
    return out


def _leaders_section(results: dict[str, list[Score]], hold: float, top: int) -> list[str]:
    """"Variants by marks reproduced": the ``2 top`` variants holding the most telling marks."""
    table = per_variant(results)
    done = already_reproduced(results, hold)
    telling = [m for m in MARKS if m.key not in done]
    counts = sorted(((sum(sc.share >= hold for k, sc in marks.items() if k not in done), v, i)
                     for (v, i), marks in table.items()), key=lambda c: (-c[0], c[1], c[2]))
    out = ["## Variants by marks reproduced", "",
           f"The variants that reproduce the most of the {len(telling)} marks the text does "
           f"not already reproduce, each on at least {_pct(hold)} of its seeds:", "",
           "| variant | marks reproduced | which |", "|---|---|---|"]
    for n, v, i in counts[:top * 2]:
        which = [m.key for m in telling if table[(v, i)].get(m.key) is not None
                 and table[(v, i)][m.key].share >= hold]
        out.append(f"| {v} (`{i}`) | {n} of {len(telling)} | {', '.join(which) or '–'} |")
    return out


def render(results: dict[str, list[Score]], note: str, hold: float, partly: float,
           top: int = 5) -> str:
    """The markdown of ``docs/forensics.md``."""
    out = [*_intro(note), *_search_section(), *_distinct_section(results),
           *_not_searched_section(), *_marks_sections(results, hold, top),
           *_leaders_section(results, hold, top),
           "", "## Conclusion", "", *[line + "\n" for line in conclusion(results, hold)]]
    return "\n".join(out).rstrip() + "\n"


def load_results(store_path, study=STUDY_NAME, seeds: range | None = None):
    """A forensics study (default: the shipped one) and its scores: ``(spec, scores, runs)``.

    ``scores`` is :func:`evaluate`'s ``{mark key: [Score, ...]}``; ``runs`` the number of
    stored runs read.
    """
    from cartpos.study.results import open_results
    from cartpos.study.spec import Study, load_study

    spec = study if isinstance(study, Study) else load_study(study, seeds)
    cells = open_results(spec, store_path).cells(ARRAYS)
    n = sum(len(r) for r in cells.values())
    return spec, evaluate(spec, cells), n
