"""Exceptions raised by cartpos.

Every error caused by bad input subclasses :class:`ValueError`, so callers can catch
it the usual way, and the command line turns it into one line on stderr with exit code 2.
"""

from __future__ import annotations


class CartposError(ValueError):
    """Base class of every input error raised by cartpos."""


class ParameterError(CartposError):
    """A cart, agent or controller parameter is out of range or not finite."""


class UnstableStepError(ParameterError):
    """An explicit integrator was asked for a step size at or beyond its stability limit."""


class ConfigError(CartposError):
    """A run configuration (from the CLI, a dict or a file) is malformed."""


class UnknownNameError(CartposError):
    """A name (reward, integrator, schedule, keying, ...) is not registered."""


def check_choice(kind: str, value: str, allowed: list[str] | tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise :class:`UnknownNameError`.

    Parameters
    ----------
    kind : str
        What the name is for, used in the message (for example ``"integrator"``).
    value : str
        The name given.
    allowed : sequence of str
        The registered names.

    Returns
    -------
    str
        ``value`` unchanged.
    """
    if value not in allowed:
        raise UnknownNameError(
            f"unknown {kind} {value!r}; allowed: {', '.join(repr(a) for a in allowed)}"
        )
    return value


class RewardError(CartposError):
    """A user reward failed: it could not be loaded, raised, or returned something not a number."""


class NonFiniteError(CartposError):
    """A state, reward or Q-value became NaN or infinite (or a state key overflowed)."""
