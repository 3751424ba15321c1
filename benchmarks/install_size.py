"""What each install of cartpos downloads from plain PyPI: a dry run, sized from the index.

Run ``python benchmarks/install_size.py [--targets . .[deep] ...] [--index URL]``. For each
target, ``pip install --isolated --dry-run --ignore-installed --report`` resolves it against
plain PyPI (``--isolated`` ignores every pip config file and ``PIP_*`` variable, so local wheel
folders and constraints of the machine it runs on play no part), and the size of every wheel or
sdist it would fetch is read from the file's ``Content-Length``. Nothing is installed and no
package file is downloaded. Prints the date, the resolved packages that weigh most, and the
total per target, as a Markdown table; ``--json PATH`` also writes them as JSON, from which
``python docs/generate.py --install-sizes PATH`` writes the README's install-size block.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import urllib.request
from concurrent.futures import ThreadPoolExecutor

DEFAULT_TARGETS = (".", ".[ray]", ".[parquet]", ".[deep]", ".[test,deep]")
"""The installs the README names: the base package, each extra and the test command's."""


DEFAULT_INDEX = "PyPI"
"""What the record names when no ``--index`` is given: pip's own default index (an isolated
pip reads no configuration, so it is PyPI)."""


def resolve(target: str, index: str | None) -> list[dict]:
    """Return pip's dry-run install report entries for ``target`` against ``index``.

    ``None``: pip's default index (PyPI).
    """
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "report.json")
        cmd = [sys.executable, "-m", "pip", "install", "--isolated", "--dry-run",
               "--disable-pip-version-check",
               "--ignore-installed", "--quiet", "--report", report,
               *(["--index-url", index] if index else []), target]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        with open(report, encoding="utf-8") as f:
            return json.load(f)["install"]


def size_of(url: str) -> int:
    """Bytes of the file at ``url`` (its ``Content-Length``; 0 for a local path)."""
    if not url.startswith("http"):
        return 0
    req = urllib.request.Request(url, method="HEAD")
    with urllib.request.urlopen(req, timeout=60) as resp:
        return int(resp.headers.get("Content-Length", 0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", nargs="+", default=list(DEFAULT_TARGETS))
    ap.add_argument("--index", default=None, metavar="URL",
                    help="resolve against this index (default: pip's own, PyPI)")
    ap.add_argument("--top", type=int, default=5, help="heaviest packages to name per target")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    record = {"date": dt.date.today().isoformat(), "index": args.index or DEFAULT_INDEX,
              "python": sys.version.split()[0],
              "platform": f"{platform.system()} {platform.machine()}", "targets": []}
    print(f"date {record['date']}, index {record['index']}, "
          f"python {record['python']}, platform {record['platform']}")
    print("| install | packages | download | heaviest |")
    print("|---|---|---|---|")
    for target in args.targets:
        entries = resolve(target, args.index)
        urls = [e["download_info"]["url"] for e in entries]
        with ThreadPoolExecutor(8) as pool:
            sizes = list(pool.map(size_of, urls))
        names = [e["metadata"]["name"] for e in entries]
        named = sorted(zip(sizes, names, strict=True), reverse=True)
        heavy = ", ".join(f"{n} {s / 1e6:.0f} MB" for s, n in named[: args.top])
        print(f"| `pip install '{target}'` | {len(entries)} | {sum(sizes) / 1e9:.2f} GB | "
              f"{heavy} |", flush=True)
        record["targets"].append({"target": target, "packages": len(entries),
                                  "bytes": sum(sizes),
                                  "heaviest": [[n, s] for s, n in named[: args.top]]})
    if args.json:
        from pathlib import Path

        from cartpos.infra.io import write_json

        write_json(Path(args.json), record)  # atomically


if __name__ == "__main__":
    main()
