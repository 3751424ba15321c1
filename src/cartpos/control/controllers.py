"""Classical controllers: the paper's proportional controller (and room for more).

A controller is a policy ``(x, v, k) -> V`` for :func:`cartpos.learn.trajectory.rollout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cartpos.errors import ParameterError


def _quantize(V: float, clip: float | None, levels: tuple[float, ...] | None) -> float:
    if clip is not None:
        V = min(clip, max(-clip, V))
    if levels is not None:
        arr = np.asarray(levels)
        V = float(arr[int(np.argmin(np.abs(arr - V)))])
    return V


@dataclass(frozen=True)
class PController:
    """Proportional controller ``V = Kp (r - x)`` (the paper's section 4).

    Parameters
    ----------
    kp : float
        Gain in V/m, ``> 0``.
    target : float
        Target position ``r`` in m.
    clip : float, optional
        Saturate ``|V| <= clip`` volts. The paper's controller is unclipped.
    levels : tuple of float, optional
        Round the voltage to the nearest of these (the agent's voltage set); ties go to the
        first.
    """

    kp: float
    target: float = 10.0
    clip: float | None = None
    levels: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kp) and self.kp > 0):
            raise ParameterError(f"kp must be a finite number > 0 V/m, got {self.kp!r}")
        if self.clip is not None and not (math.isfinite(self.clip) and self.clip > 0):
            raise ParameterError(f"clip must be > 0 V, got {self.clip!r}")

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) at position ``x`` (m); ``v`` and ``k`` are unused."""
        return _quantize(self.kp * (self.target - x), self.clip, self.levels)


def _finite_gain(name: str, value: float, *, positive: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        need = "a finite number > 0" if positive else "finite"
        raise ParameterError(f"{name} must be {need}, got {value!r}")
    return value


def _check_clip(clip: float | None) -> None:
    if clip is not None and not (math.isfinite(clip) and clip > 0):
        raise ParameterError(f"clip must be > 0 V, got {clip!r}")


DEFAULT_CLIP = 5.0
"""Default saturation of PD and LQR, in V (the paper's voltage range is -5..5)."""

PD_REFERENCE_KP = 0.5
"""Proportional gain (V/m) that sets the default PD bandwidth: 5 V at the 10 m start error."""


@dataclass(frozen=True)
class PDController:
    """Proportional-derivative controller ``V = kp (r - x) - kd v``, saturated.

    Parameters
    ----------
    kp : float
        Position gain in V/m, ``> 0``.
    kd : float
        Velocity gain in V s/m (finite; may be negative when the model calls for it).
    target : float
        Target position ``r`` in m.
    clip : float, optional
        Saturate ``|V| <= clip`` volts (default :data:`DEFAULT_CLIP`, 5 V); ``None`` disables.
    levels : tuple of float, optional
        Round the (saturated) voltage to the nearest of these, ties to the first.

    See Also
    --------
    pd_default : the documented default tuning per integrator.
    """

    kp: float
    kd: float
    target: float = 10.0
    clip: float | None = DEFAULT_CLIP
    levels: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _finite_gain("kp", self.kp, positive=True))
        object.__setattr__(self, "kd", _finite_gain("kd", self.kd))
        _check_clip(self.clip)

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) at position ``x`` (m) and velocity ``v`` (m/s); ``k`` is unused."""
        return _quantize(self.kp * (self.target - x) - self.kd * v, self.clip, self.levels)


def pd_default(
    params,
    integrator: str,
    *,
    clip: float | None = DEFAULT_CLIP,
    levels: tuple[float, ...] | None = None,
) -> PDController:
    """The default PD: critically damped, placed on ``integrator``'s own discrete model.

    The bandwidth is that of the continuous loop ``x'' = alpha x' + beta kp (r - x)`` with
    ``kp =`` :data:`PD_REFERENCE_KP` (0.5 V/m, which asks exactly 5 V at the paper's 10 m
    start error), ``omega_n = sqrt(beta kp)`` (2.24 rad/s for the paper's cart). Both poles
    of the discrete closed loop are placed at ``exp(-omega_n dt)`` (critical damping mapped
    to discrete time) with Ackermann's formula on :func:`cartpos.control.lqr.discrete_model`.
    Placing the poles on each integrator's model matters: the continuous critically damped
    gains (``kd = (2 omega_n + alpha)/beta``) are unstable under ``paper-code``, whose
    velocity update has no ``dt``.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    clip : float, optional
        Saturation in V (default 5).
    levels : tuple of float, optional
        Voltage set to round to.
    """
    from cartpos.control.lqr import place_double_pole

    omega = math.sqrt(params.beta * PD_REFERENCE_KP)
    kp, kd = place_double_pole(params, integrator, math.exp(-omega * params.dt))
    return PDController(kp, kd, params.target, clip=clip, levels=levels)


@dataclass(frozen=True)
class LQRController:
    """State feedback ``V = -K (x - r, v)``, saturated (designed by :func:`lqr_default`).

    Parameters
    ----------
    k_x : float
        Position gain ``K[0]`` in V/m.
    k_v : float
        Velocity gain ``K[1]`` in V s/m.
    target : float
        Target position ``r`` in m.
    clip : float, optional
        Saturate ``|V| <= clip`` volts (default 5 V); ``None`` disables.
    levels : tuple of float, optional
        Round the (saturated) voltage to the nearest of these, ties to the first.
    """

    k_x: float
    k_v: float
    target: float = 10.0
    clip: float | None = DEFAULT_CLIP
    levels: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_x", _finite_gain("k_x", self.k_x))
        object.__setattr__(self, "k_v", _finite_gain("k_v", self.k_v))
        _check_clip(self.clip)

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) at position ``x`` (m) and velocity ``v`` (m/s); ``k`` is unused."""
        return _quantize(-(self.k_x * (x - self.target) + self.k_v * v), self.clip, self.levels)


def lqr_default(
    params,
    integrator: str,
    *,
    q_x: float | None = None,
    q_v: float | None = None,
    r: float | None = None,
    clip: float | None = DEFAULT_CLIP,
    levels: tuple[float, ...] | None = None,
) -> LQRController:
    """LQR designed on ``integrator``'s discrete model (see :func:`cartpos.control.lqr.lqr_design`).

    Defaults (Bryson's rule): ``q_x = 1`` per m^2, ``q_v = 0``, ``r = 1/5^2 = 0.04`` per V^2,
    i.e. 1 m of error costs as much as the full 5 V. ``None`` takes the default.
    """
    from cartpos.control.lqr import DEFAULT_Q_V, DEFAULT_Q_X, DEFAULT_R, lqr_design

    design = lqr_design(
        params, integrator,
        q_x=DEFAULT_Q_X if q_x is None else q_x,
        q_v=DEFAULT_Q_V if q_v is None else q_v,
        r=DEFAULT_R if r is None else r,
    )
    return LQRController(float(design.K[0]), float(design.K[1]), params.target, clip=clip,
                         levels=levels)
