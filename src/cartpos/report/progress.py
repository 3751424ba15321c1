"""One progress bar over the stages of a long command, weighted by what each stage costs.

A stage that takes 18 s must not count as one tick beside figures of half a second each, or
the bar stalls on it and its ETA is wrong. :class:`StageBar` counts in *expected seconds*:
each stage has a cost (measured: :data:`DEFAULT_COSTS` on the default run, or the timings a
previous run in the same folder recorded), a stage moves the bar by its cost when it ends,
and a long stage reports how far it is (:meth:`StageBar.part`). The time left is the remaining
expected seconds times the pace of the stages done, never more than twice the remaining
expected seconds (:meth:`StageBar.eta_s`); a thread keeps the output alive through a long
stage (the bar refreshed on a terminal, timestamped lines elsewhere).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm

from cartpos.infra import heartbeat
from cartpos.infra.heartbeat import bar_fits, notice, seconds_words

format_interval = tqdm.format_interval

DEFAULT_COSTS = {"claims": 0.5, "figures": 19.4, "baselines": 3.1, "beyond": 18.5,
                 "study report": 16.2, "report": 1.0}
"""Seconds each stage of ``cartpos reproduce`` took in the default run (1000 seeds, 2 cores),
used until a folder has timings (``--deep`` adds :data:`cartpos.report.beyond.STAGE_COSTS`'s deep
agents to ``beyond``)."""


ETA_FLOOR = 0.5
"""The time left is never less than this share of the remaining measured time
(:meth:`StageBar.eta_s`)."""

TIME_FRACTION_CAP = 0.9
"""How much of a stage its time alone can count as done (:meth:`StageBar.remaining_cost`)."""


def measured_costs(out: Path, runs: int, deep: bool = False, deep_cost: float = 0.0,
                   estimates: dict[str, float] | None = None) -> dict[str, float]:
    """:data:`DEFAULT_COSTS`, updated by ``out/timings.json`` of a previous run of ``runs`` runs.

    ``estimates`` (stage -> s, from the run's size) replace the defaults they name. A
    missing or unreadable file, or one of another size of run, leaves those. With
    ``deep`` (``--deep``) the default ``beyond`` cost grows by ``deep_cost`` (s), and a previous
    run's ``beyond`` counts only if it had the same ``deep`` setting, and a stage it reused
    (its ``reused`` list: linked, not built) not at all.
    """
    costs = {**DEFAULT_COSTS, **(estimates or {})}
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
    reused = old.get("reused") if isinstance(old.get("reused"), list) else []
    for key, value in found.items():
        if key not in reused and isinstance(value, (int, float)) and value > 0:
            costs[key] = float(value)
    return costs


class _EtaBar(tqdm):
    """A tqdm bar whose format has ``{eta}``: the owner's estimate, not tqdm's rate."""

    eta_text: Callable[[], str] = staticmethod(lambda: "?")

    @property
    def format_dict(self):  # type: ignore[override]
        d = super().format_dict
        d["eta"] = self.eta_text()
        return d


class StageBar:
    """Progress over the stages of a command on stderr, in the stages' expected seconds.

    On a terminal, a tqdm bar that a thread refreshes every
    :data:`cartpos.infra.heartbeat.TTY_EVERY_S`, so its elapsed time runs on through a long
    stage; elsewhere (a CI log, a pipe) plain timestamped lines naming the stage: the first
    once the command has run :data:`cartpos.infra.heartbeat.QUIET_S`, then one every
    :data:`cartpos.infra.heartbeat.LINE_EVERY_S`, and one at the end (a command that fails at
    once thus prints only its error, as with the bar's delay). The time left
    (:meth:`eta_s`) comes from the stages' measured costs, scaled by how fast the finished
    stages went, and is never more than twice the remaining measured time.

    Parameters
    ----------
    stages : dict
        Stage name -> expected cost (s), in the order they run.
    desc : str
        The bar's label.
    disable : bool
        No output (the stages still run). The bar appears after half a second, so a command
        that fails at once prints only its error.
    lines : bool, optional
        Plain timestamped lines instead of a bar (default: when stderr is not a terminal with
        a width, :func:`cartpos.infra.heartbeat.bar_fits`).
    clock : callable
        The clock of the stages' times (s; ``time.monotonic``).
    """

    def __init__(self, stages: dict[str, float], desc: str, *, disable: bool = False,
                 lines: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.costs = {k: max(float(v), 1e-3) for k, v in stages.items()}
        self.desc = desc
        if not disable:
            heartbeat.spoke()
        self.disable = disable
        self.lines = (not bar_fits()) if lines is None else lines
        self.bar = _EtaBar(total=sum(self.costs.values()), desc=desc, file=sys.stderr,
                           disable=disable or self.lines, dynamic_ncols=True, delay=0.5,
                           bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                      "[{elapsed}<{eta}{postfix}]")
        self.bar.eta_text = lambda: format_interval(self.eta_s())
        self.n = 0.0  # expected seconds done (the bar's position)
        self._base = 0.0  # expected seconds of the stages already done
        self._current: str | None = None
        self._what = ""
        self._fraction = 0.0
        self._done: list[str] = []
        self._done_actual = 0.0  # seconds the finished stages took
        self._t0 = self.clock()
        self._t_stage = self._t0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if not disable:
            self._thread = threading.Thread(target=self._beat, name="cartpos-stagebar",
                                            daemon=True)
            self._thread.start()

    # ------------------------------------------------------------------ time left
    def remaining_cost(self) -> float:
        """Expected seconds still to run: the stages not started and the current one's rest.

        The current stage counts as done by its reported fraction or by its time so far (over
        its cost at the pace of what is done), whichever is further, the time at most
        :data:`TIME_FRACTION_CAP`: so the time left falls through a long stage that reports
        no parts, and a stage that overruns its estimate still shows some time left.
        """
        rest = sum(c for k, c in self.costs.items() if k not in self._done and k != self._current)
        if self._current is not None:
            cost = self.costs[self._current]
            by_time = (self.clock() - self._t_stage) / (cost * self._pace(bound=False))
            rest += (1.0 - max(self._fraction, min(by_time, TIME_FRACTION_CAP))) * cost
        return rest

    def eta_s(self) -> float:
        """Seconds left: :meth:`remaining_cost` times the finished stages' pace, within bounds.

        The pace is the time taken over the expected cost of what is done (the finished
        stages and the reported part of the current one; 1 before any). The time left is at
        most twice the remaining measured time, so one slow stage (a compile, a loaded
        machine) cannot blow the estimate up to hours, and at least :data:`ETA_FLOOR` of it,
        so a short stage that ran far under its estimate (loading runs) cannot make a long
        one ahead read as seconds.
        """
        rest = self.remaining_cost()
        return min(max(rest * self._pace(bound=False), ETA_FLOOR * rest), 2.0 * rest)

    # ------------------------------------------------------------------ stages
    @contextmanager
    def stage(self, name: str) -> Iterator[StageBar]:
        """Run a stage: its name is shown, and the bar moves by its cost when it ends."""
        self._current, self._what, self._fraction = name, "", 0.0
        self._t_stage = self.clock()
        self.bar.set_postfix_str(name)
        try:
            yield self
        finally:
            self._done_actual += self.clock() - self._t_stage
            self._done.append(name)
            self._base += self.costs[name]
            self._move_to(self._base)
            self._current = None

    def _pace(self, bound: bool = True) -> float:
        """Seconds taken per expected second of what is done (1 before anything is).

        What is done: the finished stages and the reported part of the current one;
        ``bound``: at most 2.
        """
        done = sum(self.costs[k] for k in self._done)
        taken = self._done_actual
        if self._current is not None and self._fraction > 0:
            done += self._fraction * self.costs[self._current]
            taken += self.clock() - self._t_stage
        pace = taken / done if done > 0 else 1.0
        return min(pace, 2.0) if bound else pace

    def part(self, fraction: float, what: str | None = None) -> None:
        """Within the current stage: ``fraction`` (0-1) of it is done; ``what`` it is doing."""
        if self._current is None:
            return
        f = min(max(float(fraction), 0.0), 1.0)
        self._fraction = max(self._fraction, f)
        if what:
            self._what = what
            self.bar.set_postfix_str(f"{self._current}: {what}", refresh=False)
        self._move_to(self._base + f * self.costs[self._current])

    def _move_to(self, n: float) -> None:
        if n > self.n:
            self.n = n
        if self.n > self.bar.n:
            self.bar.update(self.n - self.bar.n)
        else:
            self.bar.refresh()

    # ------------------------------------------------------------------ output
    def _line(self) -> str:
        total = sum(self.costs.values())
        where = self._current or "between stages"
        if self._what:
            where += f": {self._what}"
        return (f"{self.desc}: {100 * self.n / total:3.0f}%, {where}, "
                f"{seconds_words(self.clock() - self._t0)} so far, about "
                f"{seconds_words(self.eta_s())} left")

    def _beat(self) -> None:
        """The thread: refresh the bar (terminal) or write a timestamped line (elsewhere).

        Off a terminal the first line comes once the command has run
        :data:`~cartpos.infra.heartbeat.QUIET_S`, and the next ones every
        :data:`~cartpos.infra.heartbeat.LINE_EVERY_S` whatever the stage (the thread looks
        every :data:`~cartpos.infra.heartbeat.TTY_EVERY_S`).
        """
        last = None
        while not self._stop.wait(heartbeat.TTY_EVERY_S):
            try:
                if not self.lines:
                    self.bar.refresh()
                    continue
                now = self.clock()
                due = (heartbeat.quiet_left(heartbeat.QUIET_S, self._t0) <= 0.0
                       if last is None else now - last >= heartbeat.LINE_EVERY_S)
                if due:
                    notice(self._line())
                    last = now
            except (OSError, ValueError):  # stderr went away: stop speaking
                return

    def write(self, text: str) -> None:
        """A line above the bar."""
        if self.lines:
            if not self.disable:
                notice(text)
            return
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        """End the bar; called while an exception propagates, it clears its line instead.

        So a failure's one-line message is not preceded by a half-done bar.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        failed = sys.exc_info()[0] is not None
        if failed:
            self.bar.leave = False
        self.bar.close()
        took = self.clock() - self._t0
        if self.lines and not self.disable and not failed and took >= heartbeat.QUIET_S:
            notice(f"{self.desc}: done in {seconds_words(took)}")


__all__ = ["DEFAULT_COSTS", "StageBar", "measured_costs"]
