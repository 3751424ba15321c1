"""Count the cases of the hostile suite, so the number can be quoted.

Run ``python benchmarks/count_hostile.py [--json]`` from the repository. It asks pytest to
collect (not run) the hostile suite: every ``tests/test_hostile_*.py`` file and
``tests/test_malformed_inputs.py`` (bad arguments to every other command). Each collected case
is one hostile input: a parametrized test counts once per parameter set. It prints the count
per file and per test function, and the total; ``--json`` prints the same as JSON. The suite
runs in CI with the rest of ``tests/`` (``.ci/run``).

Cases that cannot run somewhere are still counted (they are collected): the read-only cases
skip when run as root, whom permissions do not bind, and the Parquet cases need pyarrow.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FILES = ("test_hostile_*.py", "test_malformed_inputs.py")
"""The hostile suite, as file patterns under ``tests/``."""


def suite_files(root: Path = ROOT) -> list[Path]:
    """The files of the hostile suite."""
    out: list[Path] = []
    for pattern in FILES:
        out += sorted((root / "tests").glob(pattern))
    return out


def collect(files: list[Path]) -> list[str]:
    """Node ids of every collected case of ``files`` (pytest ``--collect-only``)."""
    cmd = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
           *map(str, files)]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    ids = [ln for ln in res.stdout.splitlines() if "::" in ln]
    if res.returncode != 0 or not ids:
        sys.stderr.write(res.stdout[-2000:] + res.stderr[-2000:])
        raise SystemExit(f"count_hostile: pytest could not collect the suite (exit "
                         f"{res.returncode})")
    return ids


def main(argv: list[str] | None = None) -> int:
    """Print the counts; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = ap.parse_args(argv)
    ids = collect(suite_files())
    per_file = Counter(i.split("::")[0] for i in ids)
    per_test = Counter(i.split("[")[0] for i in ids)
    if args.json:
        print(json.dumps({"total": len(ids), "files": dict(per_file),
                          "tests": dict(per_test)}, indent=2, sort_keys=True))
        return 0
    for f, n in sorted(per_file.items()):
        print(f"{n:5d}  {f}")
        for t, m in sorted(per_test.items()):
            if t.startswith(f + "::"):
                print(f"{m:9d}  {t.split('::', 1)[1]}")
    print(f"{len(ids):5d}  hostile cases in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
