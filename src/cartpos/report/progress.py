"""One progress bar over the stages of a long command, weighted by what each stage costs.

A stage that takes 18 s must not count as one tick beside figures of half a second each, or
the bar stalls on it and its ETA is wrong. :class:`StageBar` counts in *expected seconds*:
each stage has a cost (measured: :data:`DEFAULT_COSTS` on the default run, or the timings a
previous run in the same folder recorded), a stage moves the bar by its cost when it ends,
and a long stage reports how far it is (:meth:`StageBar.part`) so the bar never sits still.
tqdm's rate then turns the remaining expected seconds into an ETA for this machine.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm

DEFAULT_COSTS = {"claims": 0.5, "figures": 19.4, "baselines": 3.1, "beyond": 18.5,
                 "study report": 16.2, "report": 1.0}
"""Seconds each stage of ``cartpos reproduce`` took in the default run (1000 seeds, 2 cores),
used until a folder has timings (``--deep`` adds :data:`cartpos.report.beyond.STAGE_COSTS`'s deep
agents to ``beyond``)."""


def measured_costs(out: Path, runs: int, deep: bool = False,
                   deep_cost: float = 0.0) -> dict[str, float]:
    """:data:`DEFAULT_COSTS`, updated by ``out/timings.json`` of a previous run of ``runs`` runs.

    A missing or unreadable file, or one of another size of run, leaves the defaults. With
    ``deep`` (``--deep``) the default ``beyond`` cost grows by ``deep_cost`` (s), and a previous
    run's ``beyond`` counts only if it had the same ``deep`` setting.
    """
    costs = dict(DEFAULT_COSTS)
    if deep:
        costs["beyond"] += deep_cost
    try:
        old = json.loads((Path(out) / "timings.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return costs
    if not isinstance(old, dict) or old.get("runs") != runs:
        return costs
    sections = old.get("sections_s") if isinstance(old.get("sections_s"), dict) else {}
    found = {"figures": old.get("figures_s"), "baselines": sections.get("baselines"),
             "beyond": sections.get("beyond") if bool(old.get("deep")) == deep else None,
             "study report": sections.get("study")}
    for key, value in found.items():
        if isinstance(value, (int, float)) and value > 0:
            costs[key] = float(value)
    return costs


class StageBar:
    """A tqdm bar on stderr whose units are the stages' expected seconds.

    Parameters
    ----------
    stages : dict
        Stage name -> expected cost (s), in the order they run.
    desc : str
        The bar's label.
    disable : bool
        No bar (the stages still run). It appears after half a second, so a command that
        fails at once prints only its error.
    """

    def __init__(self, stages: dict[str, float], desc: str, *, disable: bool = False) -> None:
        self.costs = {k: max(float(v), 1e-3) for k, v in stages.items()}
        self.bar = tqdm(total=sum(self.costs.values()), desc=desc, file=sys.stderr,
                        disable=disable, dynamic_ncols=True, delay=0.5,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                   "[{elapsed}<{remaining}{postfix}]")
        self._base = 0.0  # expected seconds of the stages already done
        self._current: str | None = None

    @contextmanager
    def stage(self, name: str) -> Iterator[StageBar]:
        """Run a stage: its name is shown, and the bar moves by its cost when it ends."""
        self._current = name
        self.bar.set_postfix_str(name)
        try:
            yield self
        finally:
            self._base += self.costs[name]
            self._move_to(self._base)
            self._current = None

    def part(self, fraction: float, what: str | None = None) -> None:
        """Within the current stage: ``fraction`` (0-1) of it is done; ``what`` it is doing."""
        if self._current is None:
            return
        f = min(max(float(fraction), 0.0), 1.0)
        if what:
            self.bar.set_postfix_str(f"{self._current}: {what}", refresh=False)
        self._move_to(self._base + f * self.costs[self._current])

    def _move_to(self, n: float) -> None:
        if n > self.bar.n:
            self.bar.update(n - self.bar.n)
        else:
            self.bar.refresh()

    def write(self, text: str) -> None:
        """A line above the bar."""
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        """End the bar; called while an exception propagates, it clears its line instead.

        So a failure's one-line message is not preceded by a half-done bar.
        """
        if sys.exc_info()[0] is not None:
            self.bar.leave = False
        self.bar.close()


__all__ = ["DEFAULT_COSTS", "StageBar", "measured_costs"]
