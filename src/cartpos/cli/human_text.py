"""Human output of the commands: words and rounded numbers with units, never Python values."""

from __future__ import annotations

import math

from cartpos.core.dynamics import DEFAULT_INTEGRATOR


def num(x: float | int | None, unit: str = "", digits: int = 4) -> str:
    """``x`` rounded to ``digits`` significant digits, with its unit (``"-"`` if undefined)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, int) or (float(x).is_integer() and abs(x) < 1e15):
        text = f"{int(x):,}"
    else:
        text = f"{x:.{digits}g}"
    if text in ("-0", "-0.0"):
        text = "0"
    return f"{text} {unit}" if unit else text


def plural(n: int, word: str) -> str:
    """``"1 step"``, ``"2 steps"``, ``"1,000 samples"``."""
    return f"{n:,} {word}" if n == 1 else f"{n:,} {word}s"


def integrator_label(name: str) -> str:
    """``"euler (default)"`` for :data:`cartpos.core.dynamics.DEFAULT_INTEGRATOR`, else ``name``."""
    return f"{name} (default)" if name == DEFAULT_INTEGRATOR else name


def physics_words(integrator: str, dt: float) -> str:
    """``"with euler (default), dt 0.2 s"``: the physics a command used, in its output."""
    return f"with {integrator_label(integrator)}, dt {num(dt, 's')}"


def describe_rollout(m: dict, steps: int, band: float = 1.0) -> str:
    """Words for the metrics of a rollout (:func:`cartpos.analysis.metrics.trajectory_metrics`).

    Parameters
    ----------
    m : dict
        The metrics.
    steps : int
        The rollout's horizon, in steps (to say "no steady state within 50 steps").
    band : float
        Half-width of the settling band, in m.
    """
    def at(step: int, seconds: float | None) -> str:
        return f"step {step:,}" + ("" if seconds is None else f" ({num(seconds, 's')})")

    parts = []
    if m.get("total_reward") is not None:
        parts.append(f"total reward {num(m['total_reward'])}")
    if m.get("terminated"):
        parts.append(f"leaves the track at step {m['n_steps']:,}")
        return ", ".join(parts)
    s = m.get("settle_step")
    if s is None:
        parts.append(f"never stays within r ± {num(band, 'm')}")
    else:
        paper = m.get("settle_step_paper")
        parts.append(f"within r ± {num(band, 'm')} from {at(s, m.get('settle_time_s'))}"
                     + ("" if paper is None else f" (paper's count {paper:,})"))
    k = m.get("steady_start")
    if k is None:
        parts.append(f"no steady state within {steps:,} steps")
    else:
        parts.append(f"steady state from {at(k, m.get('steady_time_s'))}, period "
                     f"{plural(m['steady_period'], 'step')}, width {num(m['steady_width'], 'm')}, "
                     f"{num(m['distance_to_target'], 'm')} from r")
    return "; ".join(parts)


def summary_lines(metrics: dict[str, dict], runs: int) -> list[str]:
    """Lines of a ``--seeds`` summary: each metric's median [95% interval] over the runs."""
    lines = ["  median [95% interval] over runs:"]
    width = max(len(s["label"]) for s in metrics.values())
    for s in metrics.values():
        unit = s["unit"]
        if s["median"] is None:
            lines.append(f"    {s['label']:<{width}}  undefined on every run")
            continue
        value = num(s["median"], unit)
        if s["ci_low"] is not None:
            value += f" [{num(s['ci_low'])}, {num(s['ci_high'])}]"
        else:
            value += " [interval needs >= 6 runs]"
        defined = "" if s["runs"] == runs else f"  ({s['runs']:,} of {runs:,} runs)"
        lines.append(f"    {s['label']:<{width}}  {value}{defined}")
    return lines


def rate(x: float, unit: str) -> str:
    """A rate in words with an SI prefix: ``"8.12 M steps/s"``, ``"950 steps/s"``."""
    for prefix, size in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if x >= size:
            return f"{x / size:.3g} {prefix} {unit}"
    return f"{x:.3g} {unit}"
