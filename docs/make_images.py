"""Regenerate the README's images (``docs/img/*.png``) from a fresh ``cartpos reproduce`` run.

Run from the repository root::

    python docs/make_images.py               # cartpos reproduce --seeds 50 into a temp folder
    python docs/make_images.py --seeds 1000  # the default run's seed count (slower)

It runs ``cartpos reproduce --seeds N --no-baselines --no-progress --out <temporary folder>``
(the same code as the command) and copies the figures listed in :data:`IMAGES` into
``docs/img/``. The README's figures show seed 0 and the robustness maps of seeds 0-2, so any
``--seeds`` of 3 or more gives the same images; 50 keeps the run to about 30-40 s. Add a
figure to the README by adding its path (relative to the report folder) to :data:`IMAGES`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

IMAGES: tuple[str, ...] = (
    "figures/fig00_dynamics_finding.png",
    "figures/fig14_r3_sample100_paper-code.png",
    "beyond/robustness_overview_paper-code.png",
)
"""The report files the README shows, relative to the ``cartpos reproduce`` output folder."""

DOCS_IMG = Path(__file__).resolve().parent / "img"


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height (px) of a PNG, read from its header."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def make_images(seeds: int = 50, dest: Path = DOCS_IMG) -> list[Path]:
    """Run ``cartpos reproduce`` in a temporary folder and copy :data:`IMAGES` to ``dest``."""
    from cartpos.cli.main import main
    from cartpos.infra.io import write_bytes

    with tempfile.TemporaryDirectory(prefix="cartpos-docs-") as tmp:
        run = Path(tmp) / "results"
        argv = ["reproduce", "--seeds", str(seeds), "--no-baselines", "--no-progress",
                "--out", str(run)]
        print("cartpos " + " ".join(argv[:-1]) + " <temporary folder>", flush=True)
        code = main(argv)
        if code:
            raise SystemExit(code)
        written = []
        for rel in IMAGES:
            data = (run / rel).read_bytes()
            target = write_bytes(Path(dest) / Path(rel).name, data)
            w, h = png_size(data)
            print(f"{target}: {w} x {h} px, {len(data) / 1024:.0f} KiB")
            written.append(target)
    return written


def main(argv: list[str] | None = None) -> int:
    """Command line of the script; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeds of the run (50)")
    parser.add_argument("--dest", type=Path, default=DOCS_IMG,
                        help=f"folder to copy the images into ({DOCS_IMG})")
    args = parser.parse_args(argv)
    make_images(args.seeds, args.dest)
    return 0


if __name__ == "__main__":
    sys.exit(main())
