"""The package's version, in one place, and a fingerprint of the code that runs.

``cartpos.__version__``, ``cartpos --version`` and the claims of ``cartpos reproduce`` read it
here, so no layer below the top imports the package's ``__init__`` for it.
:func:`code_fingerprint` changes with any edit of the package's source, so outputs keyed by
it (:mod:`cartpos.report.reuse`) are rebuilt after a code change, even within one version.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__version__ = "0.1.0"

SOURCE_SUFFIXES: tuple[str, ...] = (".py", ".toml")
"""Files of the package that :func:`code_fingerprint` reads (its code and shipped studies)."""


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 (hex) over the package's source files: each one's relative path and bytes.

    Every ``.py`` and ``.toml`` file under the installed ``cartpos`` folder counts (the shipped
    study files included; ``__pycache__`` not), in sorted order, so the same source gives the
    same fingerprint wherever it is installed.
    """
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(__version__.encode("ascii"))
    paths = sorted(p for p in root.rglob("*")
                   if p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts
                   and p.is_file())
    for path in paths:
        data = path.read_bytes()
        digest.update(f"{path.relative_to(root).as_posix()}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()
