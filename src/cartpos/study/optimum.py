"""The optimum of a cell's task, for the report's optimality gap: ONE adapter to cartpos.optimal.

:func:`best_total` is the only place the study calls :mod:`cartpos.optimal`. It asks for the
best total reward over the cell's horizon for the cell's cart, integrator, voltage set and
reward (:func:`cartpos.optimal.best_total_reward`, which takes any reward spec), and returns
``{"value", "proven", "bound", "note"}``: ``proven`` is True only when the optimizer proves
``value`` optimal; otherwise ``bound`` is a proven upper bound (or ``None``) and the report
says "not proven". A task the optimizer refuses gives ``value = None`` with the reason in
``note``.
"""

from __future__ import annotations

import functools

from cartpos.config import TrainConfig
from cartpos.errors import CartposError


def _key(config: TrainConfig) -> tuple:
    return (config.cart, config.integrator, config.reward, tuple(config.voltages), config.steps)


@functools.lru_cache(maxsize=256)
def _solve(params, integrator: str, reward: str, voltages: tuple[float, ...], steps: int) -> dict:
    try:
        from cartpos import optimal
    except ImportError:  # pragma: no cover - optimal is part of the package
        return {"value": None, "proven": False, "bound": None, "note": "cartpos.optimal missing"}
    try:
        res = optimal.best_total_reward(params, integrator, reward, voltages=voltages,
                                        steps=steps)
    except CartposError as exc:
        return {"value": None, "proven": False, "bound": None, "note": str(exc)}
    if res.value is None:
        return {"value": None, "proven": False, "bound": res.bound, "note": res.note or res.method}
    return {"value": float(res.value), "proven": bool(res.proven),
            "bound": None if res.bound is None else float(res.bound),
            "note": res.method if res.note is None else f"{res.method}: {res.note}"}


def best_total(config: TrainConfig) -> dict:
    """Best total reward of ``config``'s task (see the module docstring); memoised per task."""
    return dict(_solve(*_key(config)))
