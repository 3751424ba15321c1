"""The horizon as one linear map: positions and velocities as affine functions of the voltages.

Every integrator is linear (:func:`cartpos.control.lqr.discrete_model`), so after ``k`` steps
``x_k = cx[k] + Gx[k] @ V`` and ``v_k = cv[k] + Gv[k] @ V`` with ``V`` the whole voltage
sequence. The mixed-integer programs of :mod:`cartpos.control.optimal.milp` are built on these rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cartpos.control.lqr import discrete_model
from cartpos.core.dynamics import CartParams, check_stable
from cartpos.core.validate import as_int, as_voltages
from cartpos.errors import CartposError, ConfigError, ParameterError


@dataclass(frozen=True)
class Response:
    """Affine response of the cart over ``steps`` steps.

    Attributes
    ----------
    cx, cv : numpy.ndarray
        ``(steps + 1,)`` free response from ``(x0, v0)`` with all voltages 0 (m, m/s).
    Gx, Gv : numpy.ndarray
        ``(steps + 1, steps)``: effect of ``V_j`` (V) on ``x_k`` / ``v_k``; zero for ``j >= k``.
    """

    cx: np.ndarray
    cv: np.ndarray
    Gx: np.ndarray
    Gv: np.ndarray


def response(params: CartParams, integrator: str, steps: int) -> Response:
    """Build the :class:`Response` of ``integrator`` over ``steps`` steps."""
    A, B = discrete_model(params, integrator)
    n = int(steps)
    cx, cv = np.zeros(n + 1), np.zeros(n + 1)
    Gx, Gv = np.zeros((n + 1, n)), np.zeros((n + 1, n))
    s = np.array([params.x0, params.v0])
    imp = [B.copy()]  # imp[m] = A^m B
    for _ in range(n):
        imp.append(A @ imp[-1])
    for k in range(n + 1):
        cx[k], cv[k] = s
        s = A @ s
        for j in range(k):
            Gx[k, j], Gv[k, j] = imp[k - 1 - j]
    return Response(cx, cv, Gx, Gv)


def check_voltages(voltages) -> tuple[float, ...]:
    """Validate a voltage set as ``train`` does (:func:`cartpos.core.validate.as_voltages`).

    Returns it sorted: at least two distinct finite values (V).
    """
    try:
        vals = as_voltages(voltages)
    except CartposError:
        raise
    except (TypeError, ValueError):
        raise ConfigError(f"voltages must be numbers, got {voltages!r}") from None
    return tuple(sorted(vals))


def grid_step(voltages: tuple[float, ...]) -> float | None:
    """Spacing of ``voltages`` if they are evenly spaced (to 1e-12 relative), else ``None``."""
    if len(voltages) < 2:
        return None
    d = np.diff(voltages)
    if np.all(np.abs(d - d[0]) <= 1e-12 * max(1.0, abs(d[0]))):
        return float(d[0])
    return None


def check_steps(steps) -> int:
    """Validate the horizon (an integer >= 1), as ``train`` does."""
    return as_int("steps", steps, 1, ParameterError)


def check_problem(params: CartParams, integrator: str, voltages, steps) -> tuple:
    """Validate a whole optimum problem; returns ``(voltages, steps)``."""
    check_stable(integrator, params)
    return check_voltages(voltages), check_steps(steps)
