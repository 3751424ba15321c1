"""The package's version, in one place.

``cartpos.__version__``, ``cartpos --version`` and the claims of ``cartpos reproduce`` read it
here, so no layer below the top imports the package's ``__init__`` for it.
"""

__version__ = "0.1.0"
