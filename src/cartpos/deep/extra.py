"""The optional ``deep`` extra: torch and stable-baselines3, imported only when needed."""

from __future__ import annotations

from cartpos.errors import CartposError

INSTALL_HINT = "pip install 'cartpos[deep]'"


def require_deep():
    """Import and return ``(torch, stable_baselines3)``, or raise a :class:`CartposError`.

    Raises
    ------
    CartposError
        If torch or stable-baselines3 is not installed; the message names the extra.
    """
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise CartposError(
            f"deep agents need torch and stable-baselines3 ({exc.name} is missing): "
            f"{INSTALL_HINT}"
        ) from None
    return torch, stable_baselines3


def deep_available() -> bool:
    """Whether the ``deep`` extra (torch, stable-baselines3) is importable."""
    try:
        require_deep()
    except CartposError:
        return False
    return True
