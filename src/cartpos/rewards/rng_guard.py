"""A fingerprint of numpy's random machinery, checked around user code.

Every run's draws come from ``numpy.random.SeedSequence(seed)`` and the generators it seeds
(see DEVELOPERS.md, Randomness), looked up in ``numpy.random`` when a run starts. A user
reward module is ordinary Python: importing or calling it could replace them (for example
``numpy.random.SeedSequence = Mine``), and then every run of the process, the built-in arms'
too, would draw other numbers under the same ``(config_id, seed)`` and be stored as if equal.

:func:`fingerprint` records what the machinery is: the identity of the names a run uses
(``SeedSequence``, ``default_rng``, ``Generator``, ``PCG64``, ``BitGenerator`` in
``numpy.random`` and its submodules) and a known-answer draw through them. :data:`BASELINE`
is taken when this module is imported, with :mod:`cartpos.rewards`, before any user module
is; :func:`check_rng` compares the machinery with it after a user module is imported, after
its trial call and after every chunk of training, and refuses the run with one line when
it changed.
"""

from __future__ import annotations

import hashlib

import numpy as np
import numpy.random as npr
import numpy.random._generator as _generator
import numpy.random.bit_generator as _bit_generator

from cartpos.errors import RewardError

_NAMES: tuple[tuple[object, str], ...] = (
    (npr, "SeedSequence"), (npr, "default_rng"), (npr, "Generator"), (npr, "PCG64"),
    (npr, "BitGenerator"), (_bit_generator, "SeedSequence"), (_generator, "default_rng"),
    (_generator, "Generator"), (np, "random"),
)
"""The module attributes a run's randomness goes through."""

KNOWN_SEED = 20_251_221
"""Seed of the known-answer draw."""


def _known_answer() -> str:
    """SHA-256 of a draw through the machinery as a run makes it (spawn, uniforms, integers)."""
    ss_u, ss_a = np.random.SeedSequence(KNOWN_SEED).spawn(2)
    u = np.random.default_rng(ss_u).random(4)
    a = np.random.default_rng(ss_a).integers(0, 11, 4)
    state = np.random.SeedSequence(KNOWN_SEED).generate_state(4)
    return hashlib.sha256(u.tobytes() + a.astype(np.int64).tobytes() + state.tobytes()
                          ).hexdigest()


def fingerprint() -> tuple:
    """What numpy's random machinery is now: the identities of :data:`_NAMES` and a draw.

    A user object standing in for one of them may raise when drawn from; that counts as a
    change too.
    """
    ids = tuple(id(getattr(mod, name, None)) for mod, name in _NAMES)
    try:
        draw = _known_answer()
    except Exception as exc:  # a stand-in that cannot draw: the machinery changed
        draw = f"raised {type(exc).__name__}"
    return (*ids, draw)


BASELINE: tuple = fingerprint()
"""The machinery as cartpos found it (taken at import, before any user module)."""


def changed() -> str:
    """``""`` if the machinery is as at import, else what differs (for the message)."""
    now = fingerprint()
    if now == BASELINE:
        return ""
    for (mod, name), old, new in zip(_NAMES, BASELINE, now, strict=False):
        if old != new:
            return f"{mod.__name__}.{name} is no longer numpy's own"
    return "a known-answer draw through numpy.random gives other numbers"


def check_rng(when: str) -> None:
    """Refuse to go on if user code changed numpy's random machinery.

    Parameters
    ----------
    when : str
        What just ran, for the message (``"importing module 'evil' of reward 'evil:r'"``).

    Raises
    ------
    RewardError
        One line: what ran, what changed, and why no run is trained with it.
    """
    what = changed()
    if what:
        raise RewardError(
            f"{when} changed numpy's random machinery ({what}); cartpos refuses to train "
            "with it, since a seed would no longer give the same draws (the built-in "
            "arms' runs too): a reward must not replace numpy.random")
