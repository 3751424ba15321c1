"""A store's readers (``study status``, ``study export``) never load the compiled engine."""

from __future__ import annotations

import subprocess
import sys

from cartpos.cli.main import main
from conftest import TINY_STUDY, study_toml

PROBE = """
import sys
from cartpos.cli.main import main
code = main(sys.argv[1:])
print(code, "numba" in sys.modules)
"""


def test_status_and_export_run_without_numba(tmp_path, monkeypatch, capsys):
    """numba's import and cache load take about a second; a reader has no use for them."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(study_toml(TINY_STUDY))
    assert main(["study", "run", "tiny.toml", "--store", "s.sqlite", "--no-progress"]) == 0
    capsys.readouterr()
    for argv in (["status"], ["export", "--format", "csv", "--out", "runs.csv"]):
        out = subprocess.run([sys.executable, "-c", PROBE, "study", argv[0], "tiny.toml",
                              "--store", "s.sqlite", *argv[1:]], cwd=tmp_path, check=True,
                             capture_output=True, text=True).stdout
        assert out.splitlines()[-1] == "0 False", (argv, out)
    assert (tmp_path / "runs.csv").read_text().count("\n") == 1 + 24  # header and every run
    import cartpos.study

    assert cartpos.study.run_study.__module__ == "cartpos.study.runner"  # still there, lazily
