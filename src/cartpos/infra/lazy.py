"""A package's names imported on first use (PEP 562), so importing the package stays light.

``cartpos``, ``cartpos.deep``, ``cartpos.report`` and ``cartpos.study`` export names whose
modules are heavy (the compiled engine, Gymnasium, stable-baselines3, matplotlib): each
builds its ``__getattr__`` and ``__dir__`` here from a table of where the names live.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

__all__ = ["lazy_names"]


def lazy_names(namespace: dict, where: Mapping[str, str | tuple[str, str | None]],
               ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """A package's ``__getattr__`` and ``__dir__`` that import ``where``'s names on first use.

    Parameters
    ----------
    namespace : dict
        The package's ``globals()``. A name, once imported, is kept there, so later lookups
        are plain attribute reads.
    where : mapping of str to str or (str, str or None)
        Each lazy name's module (its attribute of the same name), or ``(module, attribute)``,
        with ``attribute`` ``None`` for the module itself.

    Returns
    -------
    (callable, callable)
        The module's ``__getattr__`` (``AttributeError`` naming any other name) and
        ``__dir__`` (its globals and the lazy names).
    """
    package = namespace["__name__"]

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        spec = where[name]
        module, attribute = (spec, name) if isinstance(spec, str) else spec
        loaded = importlib.import_module(module)
        value = loaded if attribute is None else getattr(loaded, attribute)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
