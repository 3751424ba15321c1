"""Each integrator's discrete model, discrete-time LQR and pole placement.

Every integrator of :mod:`cartpos.core.dynamics` is linear in ``(x, v, V)``: one step is
``s_{k+1} = A s_k + B V_k`` with ``s = (x, v)``. :func:`discrete_model` reads ``A`` and ``B``
off :func:`cartpos.core.dynamics.transition` applied to unit inputs, so the model is exactly the
update the agents see (for ``exact`` it equals ``scipy.signal.cont2discrete`` with a
zero-order hold to rounding).

Controllers act on the error state ``e = (x - r, v)``: since ``A (r, 0) = (r, 0)`` for every
integrator (a cart at rest stays at rest with ``V = 0``), ``e`` obeys the same model
``e_{k+1} = A e_k + B V_k``, and the state feedback ``V = -K e`` drives the cart to ``r``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from cartpos.core.dynamics import CartParams, check_stable, track_of, transition
from cartpos.errors import ParameterError

DEFAULT_Q_X = 1.0
"""Default LQR weight on the squared position error, per m^2 (Bryson: 1 m is "large")."""
DEFAULT_Q_V = 0.0
"""Default LQR weight on the squared velocity, per (m/s)^2 (velocity itself is not penalised)."""
DEFAULT_R = 0.04
"""Default LQR weight on the squared voltage, per V^2 (Bryson: ``1/5^2``, 5 V is the limit)."""


def discrete_model(params: CartParams, integrator: str) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(A, B)`` of one step of ``integrator``: ``s_{k+1} = A s_k + B V_k``.

    Parameters
    ----------
    params : CartParams
        The cart (``alpha`` in 1/s, ``beta`` in m/(s^2 V), ``dt`` in s).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.

    Returns
    -------
    A : numpy.ndarray
        ``(2, 2)`` state matrix of ``s = (x, v)`` (m, m/s).
    B : numpy.ndarray
        ``(2,)`` input vector, in (m/V, m/(s V)).

    Notes
    -----
    The columns are :func:`~cartpos.core.dynamics.transition` applied to ``(1, 0, 0)``,
    ``(0, 1, 0)`` and ``(0, 0, 1)``; every step function is linear with no constant term, so
    this is exact.

    Examples
    --------
    >>> A, B = discrete_model(CartParams(), "paper-code")
    >>> A.tolist(), B.tolist()
    ([[1.0, 0.0], [0.0, 0.0]], [2.0, 10.0])
    """
    track = track_of(params, integrator)

    def f(x: float, v: float, V: float) -> np.ndarray:
        return np.array(transition(track, x, v, V)[:2], dtype=float)

    A = np.column_stack([f(1.0, 0.0, 0.0), f(0.0, 1.0, 0.0)])
    B = f(0.0, 0.0, 1.0)
    return A, B


def _weight(name: str, value: float, *, positive: bool) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        need = "> 0" if positive else ">= 0"
        raise ParameterError(f"{name} must be a finite number {need}, got {value!r}")
    return value


@dataclass(frozen=True)
class LQRDesign:
    """A discrete-time LQR design on one integrator's model.

    Attributes
    ----------
    K : numpy.ndarray
        ``(2,)`` gain: ``V = -K (x - r, v)``; ``K[0]`` in V/m, ``K[1]`` in V s/m.
    P : numpy.ndarray
        ``(2, 2)`` solution of the discrete algebraic Riccati equation.
    A, B : numpy.ndarray
        The model (see :func:`discrete_model`).
    Q : numpy.ndarray
        ``diag(q_x, q_v)``.
    R : float
        Voltage weight, per V^2.
    """

    K: np.ndarray
    P: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: float

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of ``A - B K`` (unsaturated closed loop)."""
        return np.linalg.eigvals(self.A - np.outer(self.B, self.K))


def lqr_design(
    params: CartParams,
    integrator: str,
    q_x: float = DEFAULT_Q_X,
    q_v: float = DEFAULT_Q_V,
    r: float = DEFAULT_R,
) -> LQRDesign:
    """Design the infinite-horizon discrete LQR on ``integrator``'s own model.

    Minimises ``sum_k q_x (x_k - r)^2 + q_v v_k^2 + r V_k^2`` for ``e_{k+1} = A e_k + B V_k``.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS` (must be stable for ``params``).
    q_x : float
        Position-error weight, per m^2, ``> 0`` (default :data:`DEFAULT_Q_X`).
    q_v : float
        Velocity weight, per (m/s)^2, ``>= 0`` (default :data:`DEFAULT_Q_V`).
    r : float
        Voltage weight, per V^2, ``> 0`` (default :data:`DEFAULT_R`).

    Returns
    -------
    LQRDesign
        With ``K = (R + B' P B)^-1 B' P A`` and ``P`` from
        :func:`scipy.linalg.solve_discrete_are`.
    """
    check_stable(integrator, params)
    q_x = _weight("q_x", q_x, positive=True)
    q_v = _weight("q_v", q_v, positive=False)
    r = _weight("r", r, positive=True)
    A, B = discrete_model(params, integrator)
    Q = np.diag([q_x, q_v])
    Bm = B.reshape(2, 1)
    Rm = np.array([[r]])
    P = scipy.linalg.solve_discrete_are(A, Bm, Q, Rm)
    K = np.linalg.solve(Rm + Bm.T @ P @ Bm, Bm.T @ P @ A).ravel()
    return LQRDesign(K=K, P=P, A=A, B=B, Q=Q, R=r)


def place_double_pole(params: CartParams, integrator: str, pole: float) -> tuple[float, float]:
    """State-feedback gains ``(kp, kd)`` placing both closed-loop poles at ``pole``.

    With ``V = kp (r - x) - kd v`` the closed loop is ``A - B [kp, kd]``; Ackermann's formula
    gives the gains whose characteristic polynomial is ``(z - pole)^2``.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    pole : float
        Desired real pole in ``[0, 1)`` (0 is deadbeat).

    Returns
    -------
    kp, kd : float
        In V/m and V s/m.
    """
    pole = float(pole)
    if not (math.isfinite(pole) and 0.0 <= pole < 1.0):
        raise ParameterError(f"pole must lie in [0, 1), got {pole!r}")
    A, B = discrete_model(params, integrator)
    C = np.column_stack([B, A @ B])
    if abs(np.linalg.det(C)) < 1e-14:
        raise ParameterError(f"integrator {integrator!r} model is not controllable here")
    phi = A @ A - 2.0 * pole * A + pole * pole * np.eye(2)
    K = np.array([0.0, 1.0]) @ np.linalg.solve(C, phi)
    return float(K[0]), float(K[1])
