"""Read a study report's HTML in a real browser: does it fit the window without a horizontal scroll?

Run ``python benchmarks/html_layout.py [REPORT.html ...] [--width 1400] [--screenshot PNG]``.
Each page is opened in headless Chromium (Debian's ``chromium`` package) at ``--width`` px;
a small script added to a temporary copy of the page measures
``document.documentElement.scrollWidth`` and the right edge of every table, and the page
passes when none exceeds the width. ``--screenshot`` also saves what the browser shows (the
first page's top ``--height`` px). Without a REPORT, a small study (two arms, two strata, a few
seeds) is run and reported in a temporary folder first, and its ``report.html`` is checked.

Exit status: 0 when every page fits, 1 when one does not (the widths are printed), 2 when
Chromium is missing or a page cannot be read.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
"""Executables tried, in order."""

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--disable-dev-shm-usage", "--no-first-run")
"""Flags of every Chromium call (``--no-sandbox``: containers often run as root)."""

MEASURE = """<script>
(function () {
  var doc = document.documentElement, right = 0, widest = "";
  document.querySelectorAll("table").forEach(function (t, i) {
    var r = t.getBoundingClientRect().right + window.scrollX;
    if (r > right) { right = r; widest = "table " + (i + 1); }
  });
  var out = document.createElement("pre");
  out.id = "cartpos-layout";
  out.textContent = JSON.stringify({scroll_width: doc.scrollWidth, client_width:
    doc.clientWidth, tables: document.querySelectorAll("table").length,
    table_right: Math.ceil(right), widest: widest});
  document.body.appendChild(out);
})();
</script>"""
"""Appended to the page's body: writes the measured widths into the DOM for ``--dump-dom``."""

SMALL_STUDY = """
name = "layout"
seeds = "0:6"
strata = ["integrator"]
[base]
samples = 4
[grid]
integrator = ["paper-code", "euler"]
[[arm]]
name = "R1"
reward = "quadratic"
[[arm]]
name = "R1 + effort"
reward_expr = "-(x_next - r)**2 - 0.1*V**2"
"""
"""The study reported when no page is given (seconds of training)."""


def browser() -> str | None:
    """The first Chromium executable on ``PATH``, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def measure(page: Path, width: int = 1400, height: int = 2000, *,
            screenshot: Path | None = None, exe: str | None = None) -> dict:
    """Open ``page`` in headless Chromium at ``width`` x ``height`` px and measure it.

    Returns
    -------
    dict
        ``scroll_width`` and ``client_width`` of the document (px), ``tables``,
        ``table_right`` (the right edge of the widest table, px), ``widest`` and ``fits``
        (``scroll_width <= width`` and ``table_right <= width``).

    Raises
    ------
    FileNotFoundError
        Without Chromium, or without the page.
    RuntimeError
        When Chromium gives no measurement.
    """
    exe = exe or browser()
    if exe is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium)")
    page = Path(page).resolve()
    text = page.read_text(encoding="utf-8")
    size = f"--window-size={int(width)},{int(height)}"
    with tempfile.TemporaryDirectory(prefix="cartpos-layout-") as tmp:
        copy = Path(tmp) / page.name
        body_end = text.rfind("</body>")
        copy.write_text(text[:body_end] + MEASURE + text[body_end:] if body_end >= 0
                        else text + MEASURE, encoding="utf-8")
        profile = f"--user-data-dir={Path(tmp) / 'profile'}"
        dom = subprocess.run([exe, *FLAGS, profile, size, "--virtual-time-budget=5000",
                              "--dump-dom", copy.as_uri()], capture_output=True, text=True,
                             timeout=120, check=False).stdout
        if screenshot is not None:
            subprocess.run([exe, *FLAGS, profile, size, f"--screenshot={Path(screenshot)}",
                            page.as_uri()], capture_output=True, timeout=120, check=False)
    found = re.search(r'<pre id="cartpos-layout">(.*?)</pre>', dom, re.S)
    if not found:
        raise RuntimeError(f"{page}: Chromium gave no measurement")
    m = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    m["fits"] = bool(m["scroll_width"] <= width and m["table_right"] <= width)
    return m


def small_report(folder: Path) -> Path:
    """Run and report :data:`SMALL_STUDY` in ``folder``; the path of its ``report.html``."""
    from cartpos.cli.main import main

    study = folder / "layout.toml"
    study.write_text(SMALL_STUDY, encoding="utf-8")
    with contextlib.chdir(folder):
        for args in (["study", "run", str(study), "--no-progress"],
                     ["study", "report", str(study)]):
            if main(args) != 0:
                raise RuntimeError(f"cartpos {' '.join(args)} failed")
    return folder / "results" / "layout-report" / "report.html"


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pages", nargs="*", type=Path, help="report.html files (default: a small "
                   "study's, made in a temporary folder)")
    p.add_argument("--width", type=int, default=1400, help="window width, px (default 1400)")
    p.add_argument("--height", type=int, default=2000, help="window height, px (default 2000)")
    p.add_argument("--screenshot", type=Path, default=None,
                   help="save the first page's screenshot (PNG) here")
    args = p.parse_args(argv)
    if browser() is None:
        sys.stderr.write("html_layout.py: no Chromium found (apt-get install chromium)\n")
        return 2
    with tempfile.TemporaryDirectory(prefix="cartpos-layout-study-") as tmp:
        pages = list(args.pages) or [small_report(Path(tmp))]
        worst = 0
        for i, page in enumerate(pages):
            try:
                m = measure(page, args.width, args.height,
                            screenshot=args.screenshot if i == 0 else None)
            except (OSError, RuntimeError) as exc:
                sys.stderr.write(f"html_layout.py: {exc}\n")
                return 2
            verdict = "fits" if m["fits"] else "DOES NOT FIT"
            print(f"{page}: {verdict} at {args.width} px: scrollWidth {m['scroll_width']} px, "
                  f"{m['tables']} tables, widest ends at {m['table_right']} px "
                  f"({m['widest'] or 'none'})")
            worst = max(worst, 0 if m["fits"] else 1)
    return worst


if __name__ == "__main__":
    sys.exit(main())
