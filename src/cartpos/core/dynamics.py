"""The motor-driven cart: parameters and its four time-stepping rules.

The paper's plant is ``x'' = alpha x' + beta V`` (its equation 2), with ``alpha < 0`` and
``beta > 0``. This module holds the frozen parameters (:class:`CartParams`) and one pure
step function per integrator. The step functions use only scalar arithmetic so that the
compiled engine (:mod:`cartpos.learn.engine`) compiles *the same source* with numba and the two
agree to the bit.

Integrators
-----------
``euler``
    Forward Euler as the paper's text states: ``x' = x + dt v``, ``v' = v + dt (alpha v + beta V)``.
``semi-implicit``
    Velocity first, then the position with the new velocity (symplectic Euler).
``exact``
    Zero-order hold: the exact solution of the ODE for a voltage held over the step.
``paper-code``
    ``v' = v + (alpha v + beta V)``, then ``x' = x + dt v'``: the velocity step omits ``dt``.
    This is the update the paper's published Q-learning trajectories reveal; with
    ``alpha = -1`` the velocity forgets its past (``v' = beta V``) and the position moves by
    exactly ``dt beta V`` each step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

from cartpos.core.validate import FIELDS, as_float, check_fields
from cartpos.errors import ParameterError, UnstableStepError, check_choice

INTEGRATORS: tuple[str, ...] = FIELDS["integrator"].choices
"""Names of the integrators, in the order of their integer codes used by the engine."""

DEFAULT_INTEGRATOR = "euler"
"""The integrator of every command, config and env unless one is named: forward Euler, the
method the paper's text states (its proportional-controller figures match it). The paper's
Q-learning figures need ``paper-code`` instead (see the dynamics finding in DEVELOPERS.md)."""


def integrator_code(name: str) -> int:
    """Return the integer code of integrator ``name`` (its index in :data:`INTEGRATORS`)."""
    check_choice("integrator", name, INTEGRATORS)
    return INTEGRATORS.index(name)


def _finite(name: str, value: float) -> float:
    return as_float(name, value, ParameterError)


CART_FIELDS: tuple[str, ...] = ("alpha", "beta", "target", "x_min", "x_max", "dt", "x0", "v0")
"""Names of the cart's fields, shared by :class:`CartParams` and every run config."""


@dataclass(frozen=True)
class CartFields:
    """The cart's fields with the paper's defaults: the one place those defaults live.

    :class:`CartParams` validates them; the run configs
    (:class:`cartpos.learn.train_config.TrainConfig`,
    :class:`cartpos.deep.DeepConfig`) inherit them flat, so their records stay plain,
    and build their cart with :attr:`cart`.
    """

    alpha: float = -1.0
    beta: float = 10.0
    target: float = 10.0
    x_min: float = -10.0
    x_max: float = 20.0
    dt: float = 0.2
    x0: float = 0.0
    v0: float = 0.0

    @property
    def cart(self) -> CartParams:
        """The validated :class:`CartParams` of these fields."""
        return CartParams(**{f: getattr(self, f) for f in CART_FIELDS})

    def _check_cart(self) -> CartParams:
        """Validate the cart fields and store them as floats in this (frozen) record.

        The checks are the schema's (:data:`cartpos.core.validate.FIELDS`); returns the cart.
        """
        cart = self.cart
        for f in CART_FIELDS:
            object.__setattr__(self, f, getattr(cart, f))
        return cart


@dataclass(frozen=True)
class CartParams(CartFields):
    """Frozen, validated parameters of the cart and its task.

    Parameters
    ----------
    alpha : float
        Velocity coefficient of ``x'' = alpha x' + beta V``, in 1/s. Must be ``< 0``.
    beta : float
        Voltage gain, in m/(s^2 V). Must be ``> 0``.
    target : float
        Desired position ``r``, in m, within the bounds.
    x_min, x_max : float
        Bounds of the track, in m; a round ends when ``x`` leaves ``[x_min, x_max]``.
    dt : float
        Time step, in s, within ``[1e-9, 1e4]`` (:data:`cartpos.core.validate.DT_MIN`,
        :data:`~cartpos.core.validate.DT_MAX`).
    x0, v0 : float
        Starting position (m) and velocity (m/s) of every round.

    Every field is a finite number (not a bool) in its range of the one schema,
    :data:`cartpos.core.validate.FIELDS`: positions within ``+-1e9`` m
    (:data:`~cartpos.core.validate.POSITION_MAX`), the start velocity within ``+-1e9`` m/s
    (:data:`~cartpos.core.validate.SPEED_MAX`).

    Notes
    -----
    The defaults are the paper's: ``alpha = -1``, ``beta = 10``, ``r = 10``, bounds
    ``[-10, 20]``, ``dt = 0.2`` s, start at rest at 0. Stability of a given integrator is
    checked by :func:`check_stable`, not here, since it depends on the integrator.

    Examples
    --------
    >>> p = CartParams()
    >>> p.alpha, p.beta, p.dt
    (-1.0, 10.0, 0.2)
    >>> CartParams(alpha=1.0)
    Traceback (most recent call last):
    ...
    cartpos.errors.ParameterError: alpha must be < 0 (the paper's plant is damped), got 1.0
    """

    def __post_init__(self) -> None:
        check_fields(self, CART_FIELDS, ParameterError)  # the schema: cartpos.core.validate.FIELDS
        if not self.x_min < self.x_max:
            raise ParameterError(
                f"bounds must satisfy x_min < x_max, got [{self.x_min!r}, {self.x_max!r}]"
            )
        if not self.x_min <= self.x0 <= self.x_max:
            raise ParameterError(
                f"x0 must lie within the bounds [{self.x_min}, {self.x_max}], got {self.x0!r}"
            )
        if not self.x_min <= self.target <= self.x_max:
            raise ParameterError(
                f"target must lie within the bounds [{self.x_min}, {self.x_max}], got "
                f"{self.target!r}"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_motor(
        cls,
        *,
        eta_g: float,
        K_g: float,
        eta_m: float,
        K_t: float,
        r_mp: float,
        K_m: float,
        R_m: float,
        nu: float,
        M: float,
        **task: float,
    ) -> CartParams:
        """Build parameters from the motor constants of the paper's equation (1).

        Parameters
        ----------
        eta_g : float
            Gearbox efficiency (dimensionless, in (0, 1]).
        K_g : float
            Gearbox gear ratio (dimensionless).
        eta_m : float
            Motor efficiency (dimensionless, in (0, 1]).
        K_t : float
            Motor torque constant, in N m/A.
        r_mp : float
            Motor pinion radius, in m.
        K_m : float
            Back-EMF constant, in V s/rad.
        R_m : float
            Motor armature resistance, in ohm.
        nu : float
            Coefficient of viscous friction, in N s/m.
        M : float
            Mass of the cart, in kg.
        **task : float
            Any other :class:`CartParams` field (``target``, ``dt``, bounds, ...).

        Returns
        -------
        CartParams
            With ``alpha = -eta_g K_g^2 eta_m K_t K_m / (M R_m r_mp^2) - nu / M`` and
            ``beta = eta_g K_g eta_m K_t r_mp / (M R_m r_mp^2)``.
        """
        alpha, beta = motor_to_alpha_beta(
            eta_g=eta_g, K_g=K_g, eta_m=eta_m, K_t=K_t, r_mp=r_mp, K_m=K_m, R_m=R_m, nu=nu, M=M
        )
        return cls(alpha=alpha, beta=beta, **task)

    @classmethod
    def preset(cls, name: str, **task: float) -> CartParams:
        """Build parameters from a named preset of motor constants (see :data:`MOTOR_PRESETS`)."""
        check_choice("motor preset", name, tuple(MOTOR_PRESETS))
        return cls.from_motor(**MOTOR_PRESETS[name], **task)

    def replace(self, **changes: float) -> CartParams:
        """Return a copy with some fields changed (validated again)."""
        d = self.to_dict()
        d.update(changes)
        return CartParams(**d)

    def to_dict(self) -> dict[str, float]:
        """Return the parameters as a plain ``dict`` (a record a results store can hold)."""
        return asdict(self)

    # ------------------------------------------------------------------ derived values
    @property
    def zoh(self) -> tuple[float, float, float, float]:
        """Coefficients ``(xv, xV, vv, vV)`` of the exact zero-order-hold step.

        ``x' = x + xv v + xV V`` and ``v' = vv v + vV V``, where with ``a = alpha``,
        ``h = dt``, ``z = a h``: ``vv = e^z``, ``xv = h phi1(z)``, ``vV = beta h phi1(z)``
        and ``xV = beta h^2 phi2(z)``, with ``phi1(z) = (e^z - 1)/z`` and
        ``phi2(z) = (e^z - 1 - z)/z^2``. See :func:`zoh_phi` for how they stay accurate as
        ``alpha -> 0``.
        """
        a, b, h = self.alpha, self.beta, self.dt
        z = a * h
        e = math.expm1(z)
        vv = 1.0 + e if z >= -1.0 else math.exp(z)  # 1 + e loses digits once e^z is small
        if abs(z) >= ZOH_SERIES_BELOW:
            return (e / a, b * (e / a - h) / a, vv, b * e / a)
        phi1, phi2 = zoh_phi(z)
        return (h * phi1, b * h * h * phi2, vv, b * h * phi1)


ZOH_SERIES_BELOW = 0.1
"""``|alpha dt|`` below which :attr:`CartParams.zoh` uses the series of :func:`zoh_phi`."""


def zoh_phi(z: float) -> tuple[float, float]:
    """``phi1(z) = (e^z - 1)/z`` and ``phi2(z) = (e^z - 1 - z)/z^2`` for ``|z| < 0.1``.

    Their Taylor series ``phi1 = sum z^k/(k+1)!`` and ``phi2 = sum z^k/(k+2)!``, summed to 14
    terms (the next term is below ``1e-16`` of the sum), so both stay accurate to a few units
    in the last place however small ``z`` is, where the closed forms cancel catastrophically
    (``e^z - 1 - z`` loses ``log10(2/|z|)`` digits) and ``e / a`` degrades once ``z`` is
    subnormal. For ``|z| >= 0.1`` the closed forms lose at most a digit, and
    :attr:`CartParams.zoh` uses them (so the paper's ``alpha dt = -0.2`` and ``-0.1`` keep
    their exact float values).
    """
    phi1 = phi2 = 0.0
    term1, term2 = 1.0, 0.5  # z^0/1!, z^0/2!
    for k in range(14):
        phi1 += term1
        phi2 += term2
        term1 *= z / (k + 2)
        term2 *= z / (k + 3)
    return phi1, phi2


def motor_to_alpha_beta(
    *,
    eta_g: float,
    K_g: float,
    eta_m: float,
    K_t: float,
    r_mp: float,
    K_m: float,
    R_m: float,
    nu: float,
    M: float,
) -> tuple[float, float]:
    """Return ``(alpha, beta)`` of the paper's equation (1) from motor constants.

    See :meth:`CartParams.from_motor` for the parameters and their units.
    """
    vals = {
        "eta_g": eta_g, "K_g": K_g, "eta_m": eta_m, "K_t": K_t, "r_mp": r_mp,
        "K_m": K_m, "R_m": R_m, "M": M,
    }
    for name, value in vals.items():
        if _finite(name, value) <= 0:
            raise ParameterError(f"{name} must be > 0, got {value!r}")
    if _finite("nu", nu) < 0:
        raise ParameterError(f"nu must be >= 0, got {nu!r}")
    denom = M * R_m * r_mp**2
    alpha = -eta_g * K_g**2 * eta_m * K_t * K_m / denom - nu / M
    beta = eta_g * K_g * eta_m * K_t * r_mp / denom
    return alpha, beta


MOTOR_PRESETS: dict[str, dict[str, float]] = {
    # Quanser IP02 linear servo cart, no extra load. Values from Quanser's IP02 model set-up
    # files (config_ip02 / setup_ip02_sip): Rm = 2.6 ohm, Kt = Km = 0.00767, Kg = 3.71,
    # eta_g = eta_m = 1, r_mp = 0.5 in / 2 = 6.35e-3 m, Mc = 0.57 kg, Beq = 4.3 N s/m.
    # Gives alpha ~ -21.1 1/s, beta ~ 3.02 m/(s^2 V).
    "quanser-ip02": {
        "eta_g": 1.0, "K_g": 3.71, "eta_m": 1.0, "K_t": 0.00767, "r_mp": 6.35e-3,
        "K_m": 0.00767, "R_m": 2.6, "nu": 4.3, "M": 0.57,
    },
}
"""Documented motor-constant presets for :meth:`CartParams.preset`."""


# ---------------------------------------------------------------------- stability
def stability_limit(integrator: str, params: CartParams) -> str | None:
    """Describe why ``integrator`` is unstable for ``params``, or return ``None`` if stable.

    Forward Euler and semi-implicit Euler multiply the velocity by ``1 + alpha dt`` each step,
    which decays only for ``dt < 2/|alpha|``. The ``paper-code`` update multiplies it by
    ``1 + alpha`` whatever ``dt`` is, so it needs ``|alpha| < 2``. ``exact`` is always stable.
    """
    check_choice("integrator", integrator, INTEGRATORS)
    a, h = params.alpha, params.dt
    if integrator in ("euler", "semi-implicit") and h >= 2.0 / abs(a):
        return (
            f"integrator {integrator!r} is unstable for dt={h!r} s with alpha={a!r}: "
            f"it needs dt < 2/|alpha| = {2.0 / abs(a):.6g} s; use a smaller dt or "
            "integrator 'exact'"
        )
    if integrator == "paper-code" and abs(a) >= 2.0:
        return (
            f"integrator 'paper-code' is unstable for alpha={a!r}: its velocity factor "
            "1 + alpha needs |alpha| < 2; use integrator 'exact'"
        )
    return None


def check_stable(integrator: str, params: CartParams) -> None:
    """Raise :class:`~cartpos.errors.UnstableStepError` if ``integrator`` is unstable here."""
    msg = stability_limit(integrator, params)
    if msg is not None:
        raise UnstableStepError(msg)


# ---------------------------------------------------------------------- pure steps
# Scalar-only functions: numba compiles these very functions for the engine.
def step_euler(x: float, v: float, V: float, dt: float, alpha: float, beta: float) -> tuple:
    """Forward Euler step. Returns ``(x', v')`` in (m, m/s)."""
    return x + dt * v, v + dt * (alpha * v + beta * V)


def step_semi_implicit(
    x: float, v: float, V: float, dt: float, alpha: float, beta: float
) -> tuple:
    """Semi-implicit (symplectic) Euler step: velocity first. Returns ``(x', v')``."""
    v1 = v + dt * (alpha * v + beta * V)
    return x + dt * v1, v1


def step_paper_code(x: float, v: float, V: float, dt: float, alpha: float, beta: float) -> tuple:
    """The update behind the paper's trajectories: velocity step without ``dt``."""
    v1 = v + (alpha * v + beta * V)
    return x + dt * v1, v1


def step_exact(
    x: float, v: float, V: float, xv: float, xV: float, vv: float, vV: float
) -> tuple:
    """Exact zero-order-hold step with coefficients from :attr:`CartParams.zoh`."""
    return x + xv * v + xV * V, vv * v + vV * V


JIT_INLINE = ("off_track",)
"""Functions numba inlines where the compiled engine calls them (see ``jit_same``)."""


def off_track(x, x_min, x_max):
    """Whether position ``x`` (m) has left the track ``[x_min, x_max]`` (m).

    The one off-track test of every consumer: the reference loop, the compiled kernels (which
    compile this very function), rollouts, the envs and the vector env, the reward arrays, the
    stored runs' measures and the optimum's searches over single positions. ``x`` may be a
    number (a ``bool`` back) or an array (elementwise). A NaN position is not off the track
    (the finite checks report it first).

    >>> off_track(-0.5, 0.0, 20.0), off_track(20.0, 0.0, 20.0)
    (True, False)
    >>> import numpy as np
    >>> off_track(np.array([-1.0, 5.0, 21.0]), 0.0, 20.0).tolist()
    [True, False, True]
    """
    return (x < x_min) | (x > x_max)


def advance(
    code: int,
    x: float,
    v: float,
    V: float,
    dt: float,
    alpha: float,
    beta: float,
    xv: float,
    xV: float,
    vv: float,
    vV: float,
) -> tuple:
    """Dispatch one step on integrator ``code`` (see :data:`INTEGRATORS`).

    Returns
    -------
    tuple of float
        ``(x', v')``: position (m) and velocity (m/s) after ``dt`` seconds of voltage ``V``.
    """
    if code == 0:
        return step_euler(x, v, V, dt, alpha, beta)
    if code == 1:
        return step_semi_implicit(x, v, V, dt, alpha, beta)
    if code == 2:
        return step_exact(x, v, V, xv, xV, vv, vV)
    return step_paper_code(x, v, V, dt, alpha, beta)


class Track(NamedTuple):
    """The frozen record one transition needs: the integrator, the cart and its track.

    A plain tuple (numba passes it to compiled code as it is): integrator ``code`` (see
    :data:`INTEGRATORS`), ``dt`` (s), ``alpha`` (1/s), ``beta`` (m/(s^2 V)), the four
    zero-order-hold coefficients ``xv, xV, vv, vV`` (:attr:`CartParams.zoh`) and the track
    ``x_min, x_max`` (m). Built by :func:`track_of`; the kernels build it from their packed rows.
    """

    code: int
    dt: float
    alpha: float
    beta: float
    xv: float
    xV: float
    vv: float
    vV: float
    x_min: float
    x_max: float


def track_of(params: CartParams, integrator: str = DEFAULT_INTEGRATOR) -> Track:
    """The :class:`Track` of cart ``params`` stepped by ``integrator``."""
    return Track(integrator_code(integrator), params.dt, params.alpha, params.beta,
                 *params.zoh, params.x_min, params.x_max)


def transition(track, x, v, V):
    """One transition of the cart: ``(x', v', off)`` after ``dt`` s of voltage ``V`` (V).

    The one transition of every consumer: the reference loop, the compiled kernels (which
    compile this very function, see ``jit_same``), the rollouts, the env and the vector env
    (which call it on arrays: ``x``, ``v`` and ``V`` may be arrays, elementwise). ``track``
    is a :class:`Track`; ``off`` is :func:`off_track` of the new position. The reward and the
    shaping are the caller's (their evaluators differ by engine), on ``(x, v, V, x', v')``.

    >>> transition(track_of(CartParams(), "paper-code"), 0.0, 0.0, 5.0)
    (10.0, 50.0, False)
    """
    code, dt, alpha, beta, xv, xV, vv, vV, x_min, x_max = track
    x1, v1 = advance(code, x, v, V, dt, alpha, beta, xv, xV, vv, vV)
    return x1, v1, off_track(x1, x_min, x_max)


def step(
    state: tuple[float, float], voltage: float, params: CartParams, integrator: str = "euler"
) -> tuple[float, float]:
    """Advance the cart one time step.

    Parameters
    ----------
    state : tuple of float
        ``(x, v)``: position in m and velocity in m/s.
    voltage : float
        Motor voltage ``V`` held over the step, in V.
    params : CartParams
        The cart.
    integrator : str
        One of :data:`INTEGRATORS`.

    Returns
    -------
    tuple of float
        ``(x', v')`` after ``params.dt`` seconds.

    Examples
    --------
    >>> step((0.0, 0.0), 5.0, CartParams(), "paper-code")
    (10.0, 50.0)
    """
    code = integrator_code(integrator)
    x, v = state
    return advance(code, float(x), float(v), float(voltage), params.dt, params.alpha,
                   params.beta, *params.zoh)


def simulate(
    voltages, params: CartParams, integrator: str = "euler"
) -> tuple[list[float], list[float]]:
    """Roll the cart from ``(x0, v0)`` under a fixed voltage sequence, ignoring the bounds.

    Parameters
    ----------
    voltages : sequence of float
        One voltage per step, in V.
    params : CartParams
        The cart.
    integrator : str
        One of :data:`INTEGRATORS`.

    Returns
    -------
    positions, velocities : list of float
        ``len(voltages) + 1`` values each, starting with ``x0`` and ``v0``.
    """
    code = integrator_code(integrator)
    zoh = params.zoh
    x, v = params.x0, params.v0
    xs, vs = [x], [v]
    for V in voltages:
        x, v = advance(code, x, v, float(V), params.dt, params.alpha, params.beta, *zoh)
        xs.append(x)
        vs.append(v)
    return xs, vs
