"""``cartpos.infra.lazy.lazy_names``: a package's names imported on first use."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cartpos.infra.lazy import lazy_names


def test_a_lazy_name_is_imported_once_then_kept():
    namespace = {"__name__": "pkg"}
    getattr_, dir_ = lazy_names(namespace, {"sqrt": "math", "json_mod": ("json", None),
                                            "dumps_": ("json", "dumps")})
    import json
    import math

    assert getattr_("sqrt") is math.sqrt and namespace["sqrt"] is math.sqrt
    assert getattr_("json_mod") is json and getattr_("dumps_") is json.dumps
    assert dir_() == ["__name__", "dumps_", "json_mod", "sqrt"]
    with pytest.raises(AttributeError, match="module 'pkg' has no attribute 'nope'"):
        getattr_("nope")


def test_the_packages_export_their_lazy_names_without_loading_them():
    code = ("import sys, cartpos, cartpos.deep, cartpos.report, cartpos.study\n"
            "heavy = ('numba', 'gymnasium', 'matplotlib', 'cartpos.api', 'cartpos.study.runner')\n"
            "print([m for m in heavy if m in sys.modules])\n"
            "print('train' in dir(cartpos), 'ALGOS' in dir(cartpos.deep),\n"
            "      'reproduce' in dir(cartpos.report), 'run_study' in dir(cartpos.study))\n"
            "print(cartpos.study.run_study.__module__, 'cartpos.study.runner' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.splitlines()
    assert out == ["[]", "True True True True", "cartpos.study.runner True"]
