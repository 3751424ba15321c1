"""Regenerate the parts of README.md and docs/ that hold numbers, from a ``cartpos reproduce`` run.

The numbers in these pages are never typed: they are cut from the report of a run, so they
cannot drift from the code that measured them. Rerun after a change to the physics, the
protocol or the report::

    cartpos reproduce --out results                     # the default run: 1000 seeds
    cartpos reproduce --deep --out results-deep         # optional: the deep agents (~45 min)
    python docs/generate.py results [--deep results-deep]
    cartpos study run forensics --store results/forensics.sqlite   # optional: about 117,000 runs
    python docs/generate.py results --forensics results/forensics.sqlite
    python docs/generate.py --forensics results/forensics.sqlite --forensics-only  # or alone

What it writes
--------------
* ``README.md``: the claims table, between ``<!-- generated: claims -->`` and
  ``<!-- end generated -->``, the run's time and load between the ``run-time`` markers, the
  findings list (``findings``) and, with ``--install-sizes JSON``, the download sizes of each
  install (``install-size``, from ``python benchmarks/install_size.py --json JSON``).
* every block generated from a benchmark record (``benchmarks/records/NAME.json``, written by
  each script's ``--json`` through ``benchmarks/records.py``), in README.md, DEVELOPERS.md and
  every page of ``docs/``: the README's Speed table (``speed``), the first-compile table quiet
  beside loaded (``compile``, from ``bench_compile.py --json`` and ``--load N --json``), one
  ``record:NAME`` block per record, and the vector-env throughput table (``vector-env``) from
  ``benchmarks/vector_env.json``, the training-gap table (``train-gap``) from
  ``benchmarks/train_gap.json`` (``python benchmarks/bench_train.py``) and the store's bytes per
  run (``store-bytes``) from ``benchmarks/store_bytes.json`` (``python benchmarks/store_bytes.py``);
  alone, without a run: ``python docs/generate.py --benchmarks``.
* ``docs/claims.md``, ``docs/findings.md``, ``docs/baselines.md``, ``docs/beyond.md``: whole
  pages, each a few sections of ``report.md`` under a note saying which run they come from;
  the images they show are copied to ``docs/img/``. Without ``--deep`` the ``Deep agents``
  section of the existing ``beyond.md`` is kept as it was, with its own provenance line.
* with ``--forensics STORE`` (the store of ``cartpos study run forensics``): ``docs/forensics.md``
  (:mod:`cartpos.report.forensics`), and in ``docs/claims.md`` one line under each claim about
  the published agents naming the implementation variant that best reproduces it; with
  ``--forensics-only`` (and no ``RESULTS``) only these, every other line of the claims page
  kept as it is.
* with ``--study-report DIR`` (alone, or beside ``RESULTS``): ``docs/<study>.md`` from the
  report of ``cartpos study report`` in ``DIR`` (the example answer ``docs/reward-shaping.md``)::

      cartpos study run reward-shaping                  # results/reward-shaping.sqlite
      cartpos study report reward-shaping               # results/reward-shaping-report/
      python docs/generate.py --study-report results/reward-shaping-report

  Only the pages asked for are written: ``--study-report`` alone leaves every other page and
  the README as they are.
* the lists generated from the code, not from a run (:data:`LISTS`: the shipped studies in
  ``README.md`` and ``docs/studies.md``), with every run, or alone with ``--lists``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PAGES: dict[str, tuple[str, tuple[str, ...]]] = {
    "claims.md": ("The paper's claims, measured",
                  ("The claims", "Definitions and the verdict rule")),
    "findings.md": ("What the runs find",
                    ("The dynamics finding", "The paper's comparison of the reward functions",
                     "P-controller against Q-learning under the same integrator")),
    "baselines.md": ("Baselines and the optimum",
                     ("Baselines: the best achievable under each integrator",)),
    "beyond.md": ("Beyond the paper", ("Beyond the paper",)),
}
"""Each generated page: its title and the ``## `` sections of ``report.md`` it holds."""

DEEP_SECTION = "Deep agents"
"""The ``### `` subsection of a ``--deep`` run's Beyond section added to ``beyond.md``."""

BEGIN = "<!-- generated: {name} -->"
END = "<!-- end generated -->"


def sections(markdown: str, level: int = 2) -> dict[str, str]:
    """Split markdown into its sections of heading ``level``: ``{title: text with heading}``."""
    mark = "#" * level + " "
    out: dict[str, str] = {}
    title = None
    buf: list[str] = []
    for line in markdown.splitlines():
        if line.startswith(mark):
            if title is not None:
                out[title] = "\n".join(buf).strip() + "\n"
            title, buf = line[len(mark):].strip(), [line]
        elif title is not None:
            if line.startswith("#" * (level - 1) + " ") and level > 1:
                out[title] = "\n".join(buf).strip() + "\n"
                title, buf = None, []
            else:
                buf.append(line)
    if title is not None:
        out[title] = "\n".join(buf).strip() + "\n"
    return out


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def wall_time(timing: dict) -> float:
    """A run's wall time, s: its process's (``wall_s``: start-up included), else ``total_s``."""
    return float(timing.get("wall_s", timing["total_s"]))


def provenance(results: Path, command: str, commit: str | None = None,
               besides: str = "") -> str:
    """One sentence: the command, seeds, commit, machine, time and load of the run.

    ``besides`` names the lines of the page whose numbers come from elsewhere (and say so).
    """
    timing = json.loads((results / "timings.json").read_text(encoding="utf-8"))
    config = json.loads((results / "config.json").read_text(encoding="utf-8"))
    load = timing.get("load_average") or {}
    seen = (f", load average {load['start'][0]:g} at the start and {load['end'][0]:g} at the "
            "end" if load.get("start") and load.get("end") else "")
    seeds = len(config["seeds"])
    return (f"Generated by `python docs/generate.py` from `{command}` ({seeds} seeds, commit "
            f"`{commit or _commit()}`): {wall_time(timing):.0f} s wall on {timing['cores']} cores"
            f"{seen}. Every number below comes from that run{besides}; rerun both commands to "
            "check it.")


def deep_provenance(results: Path, commit: str | None = None) -> str:
    """Where the deep agents' numbers come from: their own, much longer, run."""
    timing = json.loads((results / "timings.json").read_text(encoding="utf-8"))
    load = timing.get("load_average") or {}
    seen = (f", load average {load['start'][0]:g} at the start and {load['end'][0]:g} at the "
            "end" if load.get("start") and load.get("end") else "")
    return (f"This section comes from another run, `cartpos reproduce --deep` (commit "
            f"`{commit or _commit()}`): {wall_time(timing):.0f} s wall on {timing['cores']} "
            f"{'core' if timing['cores'] == 1 else 'cores'}{seen}, nearly all of it training "
            "the deep agents.")


def _images(text: str, results: Path, img_dir: Path) -> str:
    """Copy the run's images a section shows into ``img_dir``; point the links there."""

    def swap(m: re.Match) -> str:
        src = results / m.group(2)
        dest = img_dir / src.name
        img_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest)
        return f"![{m.group(1)}](img/{src.name})"

    return re.sub(r"!\[([^\]]*)\]\(((?:figures|beyond)/[^)]+\.png)\)", swap, text)


def _demote_links(text: str) -> str:
    """Links to the run's own files become plain text (they live in the results folder)."""
    return re.sub(r"(?<!!)\[([^\]]+)\]\((?!https?://|img/|#)([^)]+)\)", r"\1 (`\2`)", text)


def page(title: str, names: tuple[str, ...], report: dict[str, str], results: Path,
         note: str, docs: Path) -> str:
    """A generated docs page: ``title``, the provenance ``note``, then the named sections."""
    missing = [n for n in names if n not in report]
    if missing:
        raise SystemExit(f"generate.py: report.md of {results} has no section {missing[0]!r}")
    body = "\n".join(_images(_demote_links(report[n]), results, docs / "img") for n in names)
    return f"# {title}\n\n{note}\n\n{body}".rstrip() + "\n"


def replace_block(text: str, name: str, content: str) -> str:
    """Replace the generated block ``name`` of ``text`` (markers kept) with ``content``."""
    begin = BEGIN.format(name=name)
    start = text.find(begin)
    end = text.find(END, start)
    if start < 0 or end < 0:
        raise SystemExit(f"generate.py: README.md has no block {begin} ... {END}")
    return text[:start + len(begin)] + "\n" + content.strip() + "\n" + text[end:]


def claims_table(report: dict[str, str]) -> str:
    """The claims table of the report's "The claims" section (no heading, no details)."""
    text = report["The claims"]
    text = text.split("### Claim details")[0]
    lines = [ln for ln in text.splitlines()
             if not ln.startswith("## ") and not ln.startswith("Each cell:")]
    return "\n".join(lines).strip()


def resumed(results: Path) -> bool:
    """Whether the run trained fewer runs than it reports (a resumed or repeated run)."""
    timing = json.loads((results / "timings.json").read_text(encoding="utf-8"))
    trained = timing.get("trained_runs")
    return trained is not None and trained < timing.get("runs", trained)


def run_time(results: Path) -> str:
    """The run's time, load and peak memory, as a paragraph."""
    timing = json.loads((results / "timings.json").read_text(encoding="utf-8"))
    load = timing.get("load_average") or {}
    engine_s = timing.get("engine_s") or 0.0
    first = engine_s >= 1.0  # it compiled the engine: an empty numba cache
    parts = [f"compiling the engine {engine_s:.0f} s"] if first else []
    parts += [f"training {timing['train_s'] - engine_s:.0f} s",
              f"figures {timing['figures_s']:.0f} s"]
    parts += [f"{k} {v:.0f} s" for k, v in timing.get("sections_s", {}).items()]
    seen = (f"; load average {load['start'][0]:g} at the start, {load['end'][0]:g} at the end"
            if load.get("start") and load.get("end") else "")
    peak = timing.get("peak_rss_mib")
    memory = f" and peaked at {peak:.0f} MiB of memory" if peak else ""
    run = ("The default run (1000 seeds), a first run with an empty numba cache,"
           if first else "The default run (1000 seeds)")
    return (f"{run} took {wall_time(timing):.0f} s wall on "
            f"{timing['cores']} cores ({', '.join(parts)}{seen}){memory}."
            f"{compile_note(first=first)}")


RECORDS_DIR = ROOT / "benchmarks" / "records"
"""The benchmark records (``benchmarks/records.py``): one ``NAME.json`` per benchmark."""


def bench_records():
    """The module ``benchmarks/records.py``, imported by its path (it is not in the package)."""
    import importlib.util

    name = "cartpos_benchmark_records"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / "records.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def load_record(name: str, folder: Path | None = None) -> dict | None:
    """The record ``name`` from ``folder`` (default :data:`RECORDS_DIR`), or None."""
    path = Path(folder or RECORDS_DIR) / f"{name}.json"
    return bench_records().read(path) if path.exists() else None


def fig(value: float, unit: str) -> str:
    """A figure as the pages print it: ``13.7 CPU-s``, ``746 runs/s``, ``0.65x``, ``100,008``.

    Three significant digits at most (none after the point from 100 on), a thousands comma
    from 1000 on; a ratio (``x``) with two decimals and no space; a count as an integer.
    """
    if unit == "x":
        return f"{value:.2f}x"
    if unit == "count":
        return f"{value:,.0f}"
    if abs(value) >= 100:
        text = f"{value:,.0f}"
    elif abs(value) >= 10:
        text = f"{value:.1f}"
    elif abs(value) >= 0.1:
        text = f"{value:.2f}"
    else:
        text = f"{value:.2g}"
    return f"{text} {unit}"


def figure_of(rec: dict, key: str) -> str:
    """The figure ``key`` of a record, printed (:func:`fig`)."""
    f = rec["figures"][key]
    return fig(f["value"], f["unit"])


def record_words(rec: dict) -> str:
    """Where a record's figures come from: command, commit, date, cores, load, note."""
    r = bench_records()
    commit = f" at `{rec['commit']}`" if rec.get("commit") else ""
    note = rec.get("note") or ""
    note = f" {note[:1].upper()}{note[1:].rstrip('.')}." if note else ""
    return (f"`{rec['command']}`{commit} on {rec['date']}, {rec['cores']} cores, "
            f"{r.load_words(rec)}.{note}")


def record_block(name: str, folder: Path | None = None) -> str:
    """A record as a page shows it: where it comes from, then one row per figure."""
    rec = load_record(name, folder)
    if rec is None:
        return f"No record yet: run the benchmark with `--json` (`benchmarks/records/{name}.json`)."
    lines = [record_words(rec), "", "| figure | measured |", "|---|---|"]
    lines += [f"| {f['what']} | {fig(f['value'], f['unit'])} |" for f in rec["figures"].values()]
    return "\n".join(lines)


def quick_loop_block(folder: Path | None = None) -> str:
    """DEVELOPERS.md's sentence on the quick loop's time, from ``bench_quick_loop.py``'s records.

    Quotes the record ``quick-loop`` (wall and CPU time, tests passed and skipped, cores, load
    at both ends, date) and, when it exists, ``quick-loop-nodeep`` (the same loop without the
    ``[deep]`` extra) in a second sentence.
    """
    rec = load_record("quick-loop", folder)
    if rec is None:
        return "No record yet: run `python benchmarks/bench_quick_loop.py --json`."
    r = bench_records()

    def said(rec: dict) -> str:
        data = rec.get("data", {})
        with_deep = "with" if data.get("deep_extra", True) else "without"
        cache = ("a warm numba cache" if data.get("warm_up", True)
                 else "the numba cache as it was (no warm-up run)")
        if data.get("bytecode_cache"):
            cache += " and Python's bytecode cache"
        return (f"{figure_of(rec, 'quick_loop_wall_s')} of wall time and "
                f"{figure_of(rec, 'quick_loop_cpu_s')} {with_deep} the `[deep]` extra, "
                f"{cache}, {figure_of(rec, 'quick_loop_passed')} tests passed and "
                f"{figure_of(rec, 'quick_loop_skipped')} skipped, on {rec['cores']} cores "
                f"at {r.load_words(rec)} ({rec['date']}, `{rec['command']}`")
    text = f"Measured: the quick loop took {said(rec)})."
    other = load_record("quick-loop-nodeep", folder)
    if other is not None:
        text += f" The same loop took {said(other)})."
    return text


def _compile_pair(rec: dict) -> str:
    """``"13.7 CPU-s for a first train, 12.2 CPU-s more for a first expression"``."""
    return (f"{figure_of(rec, 'first_train_compile_cpu_s')} for a first train, "
            f"{figure_of(rec, 'first_expression_compile_cpu_s')} more for a first expression")


def compile_note(folder: Path | None = None, first: bool = False) -> str:
    """A sentence on what the first run after an install adds: numba compiling the kernels.

    ``first``: the run quoted was such a first run (its time includes the compile). Quotes the
    quiet record (``compile``) and the loaded one (``compile-loaded``) of
    ``benchmarks/bench_compile.py``, whichever exist.
    """
    lead = (" Compiling alone costs" if first else
            " The first run after an install also compiles the engine:")
    parts = []
    for name in ("compile", "compile-loaded"):
        rec = load_record(name, folder)
        if rec is not None:
            parts.append(f"{_compile_pair(rec)} with {_hogs(rec)} beside it, load average "
                         f"{rec['load_start'][0]:.2g} at the start and {rec['load_end'][0]:.2g} "
                         f"at the end (`{rec['command']}`, {rec['date'][:10]})")
    if not parts:
        return " The first run after an install also compiles the engine (not measured here)."
    return f"{lead} {'; '.join(parts)}."


def _hogs(rec: dict) -> str:
    """``"no hog"`` or ``"2 CPU hogs"``: what ran beside a compile record's measurement."""
    n = (rec.get("data") or {}).get("hogs", 0)
    return "no hog" if not n else f"{n} CPU hog{'s' if n > 1 else ''}"


def compile_block(folder: Path | None = None) -> str:
    """The first-compile table of ``docs/benchmarks.md``: quiet and loaded, side by side."""
    recs = [(name, load_record(name, folder)) for name in ("compile", "compile-loaded")]
    recs = [(_hogs(rec), rec) for _, rec in recs if rec is not None]
    if not recs:
        return "No record yet: run `python benchmarks/bench_compile.py --json`."
    lines = [f"{label[:1].upper()}{label[1:]} beside it: {record_words(rec)}"
             for label, rec in recs]
    lines += ["", "CPU-seconds (user + system) a fresh process spends compiling with an empty "
              "numba cache before its first result (cold CPU time minus the same command's "
              "with the cache filled), median over the fresh caches, and the cold process's "
              "wall seconds:", "",
              "| first result | " + " | ".join(f"{label} (load {rec['load_start'][0]:.2g})"
                                               for label, rec in recs) + " |",
              "|---|" + "---|" * len(recs)]
    for key, words in (("first_train", "built-in reward (first train)"),
                       ("first_expression", "reward expression (after it)")):
        lines.append(f"| {words} | " + " | ".join(
            f"{figure_of(rec, key + '_compile_cpu_s')}, {figure_of(rec, key + '_cold_wall_s')}"
            " wall" for _, rec in recs) + " |")
    return "\n".join(lines)


SPEED_ROWS: tuple[tuple[str, str, str], ...] = (
    ("compile", "first compile, empty numba cache, no CPU hog (`bench_compile.py`)",
     "{first_train_compile_cpu_s} for a first train, {first_expression_compile_cpu_s} more "
     "for a first expression ({first_train_cold_wall_s} and {first_expression_cold_wall_s} "
     "of wall time)"),
    ("compile-loaded", "first compile beside CPU hogs (`bench_compile.py --load N`)",
     "{first_train_compile_cpu_s} for a first train, {first_expression_compile_cpu_s} more "
     "for a first expression ({first_train_cold_wall_s} and {first_expression_cold_wall_s} "
     "of wall time)"),
    ("train", "training engine, paper's protocol (`bench_train.py`)", ""),
    ("study", "the paper's study in `cartpos study run` (`bench_study.py`)",
     "{big_runs} runs in {big_wall_s} wall, {big_runs_per_s}, peak memory {big_peak_mib}"),
    ("rewards", "reward expression against the built-in reward (`bench_rewards.py`)",
     "{r1_expression_ratio} the built-in's agent-steps per CPU-second (a `module:function`: "
     "{r1_function_ratio})"),
    ("ray", "Ray, two-node cluster on this machine, against the local backend (`bench_ray.py`)",
     "{ray_runs_per_s} against {local_runs_per_s} ({ray_over_local})"),
)
"""The README's Speed table: record, what it measures, and the cell with its figures named
(``{key}``); an empty cell, or one naming a figure the record lacks, lists the record's first
three figures, each after what it is."""


def _speed_cell(rec: dict, template: str) -> str:
    shown = {key: figure_of(rec, key) for key in rec["figures"]}
    try:
        cell = template.format(**shown) if template else ""
    except KeyError:
        cell = ""
    if not cell:
        cell = "; ".join(f"{f['what']}: {fig(f['value'], f['unit'])}"
                         for f in list(rec["figures"].values())[:3])
    if (rec.get("note") or "").startswith("reduced"):
        cell += "; a reduced run (its note in benchmarks.md)"
    return cell


def speed_block(folder: Path | None = None) -> str:
    """The README's Speed table: the newest record of each benchmark, its date and load."""
    lines = ["| what (script in `benchmarks/`) | measured | date, load |", "|---|---|---|"]
    for name, what, template in SPEED_ROWS:
        rec = load_record(name, folder)
        if rec is None:
            continue
        load = f"{rec['load_start'][0]:.2g}-{rec['load_end'][0]:.2g}"
        lines.append(f"| {what} | {_speed_cell(rec, template)} | {rec['date'][:10]}, "
                     f"{load} |")
    return "\n".join(lines)


VECTOR_ENV = ROOT / "benchmarks" / "vector_env.json"
"""The last record of ``python benchmarks/bench_vector_env.py --json``."""


def _rate(x: float) -> str:
    """Env steps per CPU-second in M, three significant digits."""
    return f"{x / 1e6:.3g} M"


def _ratio(x: float) -> str:
    """A ratio: two decimals, or two significant digits below 0.1."""
    return f"{x:.2f}x" if x >= 0.1 else f"{x:.2g}x"


def vector_env_block(path: Path = VECTOR_ENV) -> str:
    """The vector-env throughput table of ``docs/benchmarks.md``, from its benchmark record.

    One row per case (reward kind and start range of the cart, then CartPole-v1's native
    vector env, and gymnax's if it was installed), one column per N: env steps per
    CPU-second (best of the rounds) and, in brackets, the ratio to the cart's built-in
    reward from the fixed start at that N, all measured in turns in one run.
    """
    rec = json.loads(Path(path).read_text(encoding="utf-8"))
    sizes = rec["sizes"]
    order: list[tuple] = []
    cells: dict[tuple, dict[int, dict]] = {}
    for r in rec["rows"]:
        key = (r["env"], r["mode"], r["reward"], r["start"])
        if key not in cells:
            order.append(key)
            cells[key] = {}
        cells[key][r["num_envs"]] = r
    note = rec.get("note") or ""
    note = f" {note[:1].upper()}{note[1:].rstrip('.')}." if note else ""
    lines = [f"`{rec['command']}` at {rec['commit']} on {rec['date']}: env steps per "
             "CPU-second of the benchmark's process (N per `step` call; best of "
             f"{rec['repeat']} rounds of {rec['seconds']:g} s per case, the cases timed in "
             "turns; per wall second in the record), random discrete actions, episodes "
             "ending at 50 steps or off the track and autoresetting; in brackets the ratio to "
             "the built-in reward from the fixed start at the same N. "
             f"{rec['cores']} cores, load average "
             f"{rec['load_start'][0]:.2g} at the start and {rec['load_end'][0]:.2g} at the "
             f"end.{note}", "",
             "| env | reward | start | " + " | ".join(f"N = {n}" for n in sizes) + " |",
             "|---|---|---|" + "---|" * len(sizes)]
    for key in order:
        env, mode, reward, start = key
        name = f"`{env}`" + ("" if mode == "native" else f" ({mode})")
        row = [name, reward, start]
        for n in sizes:
            c = cells[key].get(n)
            row.append("" if c is None else
                       f"{_rate(c['cpu_steps_per_s'])} ({_ratio(c['ratio_to_fixed_builtin'])})")
        lines.append("| " + " | ".join(row) + " |")
    kwargs = {(r["reward"], r["start"]): r["kwargs"] for r in rec["rows"]
              if r["env"].startswith("cartpos/")}
    lines += ["", "The cart cases, all `euler`: " + "; ".join(
        f"{reward}, {start}: `{kw}`" for (reward, start), kw in kwargs.items()) + "."]
    big = max(sizes)
    lines.append(f"Random starts over fixed starts at N = {big}: {rec['value']:.2f}x. "
                 f"gymnax: {rec['gymnax']}" + (" (not measured)." if rec["gymnax"] !=
                                               "installed" else "."))
    return "\n".join(lines)


TRAIN_GAP = ROOT / "benchmarks" / "train_gap.json"
"""The last record of ``python benchmarks/bench_train.py`` (the gap benchmark)."""

STORE_BYTES = ROOT / "benchmarks" / "store_bytes.json"
"""The last record of ``python benchmarks/store_bytes.py``."""


def _load(rec: dict, key: str) -> str:
    return f"{rec[key][0]:.2g}"


def train_gap_block(path: Path = TRAIN_GAP) -> str:
    """The gap table of ``docs/benchmarks.md``: each training path against the bare sketch.

    One row per path: agent-steps per second (lowest and highest of the rounds) and the
    ratio to the sketch's rate in the same round (lowest and highest).
    """
    rec = json.loads(Path(path).read_text(encoding="utf-8"))
    fields = ", ".join(f"{k} {v}" for k, v in rec["fields"].items())
    lines = [f"`{rec['command'].strip()}` at {rec['commit']} on {rec['date']}: {rec['runs']} "
             f"runs (seeds 0 to {rec['runs'] - 1}; {fields}; the paper's protocol) by each "
             f"path, {rec['rounds']} interleaved rounds; {rec['cores']} cores, load average "
             f"{_load(rec, 'load_start')} at the start and {_load(rec, 'load_end')} at the "
             "end. The command paths are timed by their process's wall time (start-up, "
             "store and output files included)."
             + (f" The sketch took {rec['steps']['sketch'] / 1e6:.2f} M agent-steps, the "
                f"package's paths {rec['steps']['package'] / 1e6:.2f} M (the same protocol, "
                "written twice)." if "steps" in rec else "")
             + (f" BEFORE is a checkout of {rec['before_commit']}: its `train_batch` is the "
                "row *train_batch (before)*, timed in the same rounds."
                if "before_commit" in rec else ""), "",
             "| path | agent-steps/s | of the sketch |", "|---|---|---|"]
    paths = ("sketch", "train_batch", "train --seeds", "study run")  # the benchmark's order
    for p in sorted(rec["value"], key=lambda p: paths.index(p) if p in paths else len(paths)):
        ratios, rates = rec["value"][p], rec["steps_per_s"][p]
        lines.append(f"| {p} | {min(rates) / 1e6:.1f}-{max(rates) / 1e6:.1f} M | "
                     f"{min(ratios):.2f}-{max(ratios):.2f} |")
    if "ceiling" in rec:
        up, top = rec["seconds"]["start-up"], rec["ceiling"]
        tb = rec["seconds"]["train_batch"]
        lines += ["", f"Start-up: `cartpos train --seeds 0:1` with the same fields took "
                  f"{min(up):.2f}-{max(up):.2f} s in the same rounds (imports, numba's cache "
                  "load, the store, one run and its files); `train_batch` took "
                  f"{min(tb):.2f}-{max(tb):.2f} s for all {rec['runs']} runs. Were the "
                  "command's training as fast as `train_batch` in process and nothing but "
                  f"that start-up on top, it would reach {min(top):.2f}-{max(top):.2f} of the "
                  "sketch: the ceiling of the *train --seeds* row at this many runs."]
    return "\n".join(lines)


def store_bytes_block(path: Path = STORE_BYTES) -> str:
    """The bytes-per-run breakdown of ``docs/benchmarks.md``, from its record.

    Two tables: what the file's pages hold (per table and index, per run), and what one run's
    ``data`` blob holds before compression, with the blob's compressed size.
    """
    rec = json.loads(Path(path).read_text(encoding="utf-8"))
    per = rec["file_bytes_per_run"]
    lines = [f"`{rec['command'].strip()}` at {rec['commit']} on {rec['date']}, on the store "
             f"of `{rec['origin']}`: {rec['runs']} runs in {rec['cells']} cells (the paper's "
             f"protocol), store schema {rec['schema_version']}: "
             f"{per:.0f} bytes per run in the file ({per / 1024:.2f} KiB; the target is at "
             f"most 2 KiB); {rec['cores']} cores, load average {_load(rec, 'load_start')} at "
             "the start.", "", "| the file's pages | bytes per run |", "|---|---|"]
    names = {"runs": "`runs` (one row a run: cell, seed, `data`)",
             "sqlite_autoindex_runs_1": "the `(cell, seed)` index",
             "cells": "`cells` (each config once, with its preset dictionary)",
             "sqlite_autoindex_cells_1": "the `config_id` index",
             "meta": "`meta`", "sqlite_autoindex_meta_1": "the `meta` index",
             "sqlite_schema": "SQLite's schema"}
    pages = rec["pages_bytes_per_run"]
    lines += [f"| {names.get(k, f'`{k}`')} | {v:.0f} |"
              for k, v in sorted(pages.items(), key=lambda kv: -kv[1])]
    raw = rec["raw_bytes_per_run"]
    lines += ["", "Every table and index but `runs` fills one page or a few whatever the runs "
              "(a fixed cost, its share of a run falls as the store grows).", "",
              f"A run's `data` blob: {rec['data_bytes_per_run']:.0f} bytes compressed "
              f"(zlib), {sum(raw.values()):.0f} before (every float kept as float64):", "",
              "| part of a run, before compression | bytes per run |", "|---|---|"]
    lines += [f"| `{k}` | {v:.0f} |" for k, v in sorted(raw.items(), key=lambda kv: -kv[1])]
    return "\n".join(lines)


RECORD_PAGES = ("README.md", "DEVELOPERS.md", "docs/*.md")
"""The pages whose record blocks :func:`benchmark_blocks` rewrites."""

RECORD_BLOCK = re.compile(r"^<!-- generated: (record:[\w.-]+) -->$", re.M)
"""A block showing one record: ``<!-- generated: record:NAME -->``."""


def record_renderers(text: str, folder: Path | None = None) -> dict[str, object]:
    """The blocks of ``text`` generated from benchmark records: block name -> renderer."""
    out: dict[str, object] = {}
    for name, render in (("compile", lambda: compile_block(folder)),
                         ("speed", lambda: speed_block(folder)),
                         ("vector-env", lambda: vector_env_block(VECTOR_ENV)),
                         ("train-gap", lambda: train_gap_block(TRAIN_GAP)),
                         ("store-bytes", lambda: store_bytes_block(STORE_BYTES)),
                         ("quick-loop", lambda: quick_loop_block(folder))):
        if BEGIN.format(name=name) in text:
            out[name] = render
    for m in RECORD_BLOCK.finditer(text):
        rec_name = m.group(1).split(":", 1)[1]
        out[m.group(1)] = lambda n=rec_name: record_block(n, folder)
    return out


def benchmark_blocks(root: Path = ROOT) -> list[Path]:
    """Rewrite every block generated from benchmark records, in every page; the pages written."""
    written = []
    pages = sorted({p for pattern in RECORD_PAGES for p in Path(root).glob(pattern)})
    for page_path in pages:
        text = original = page_path.read_text(encoding="utf-8")
        for name, render in record_renderers(text).items():
            if ((name == "vector-env" and not VECTOR_ENV.exists())
                    or (name == "train-gap" and not TRAIN_GAP.exists())
                    or (name == "store-bytes" and not STORE_BYTES.exists())):
                continue
            text = replace_block(text, name, render())
        if text != original:
            page_path.write_text(text, encoding="utf-8")
            written.append(page_path)
    return written


def kept_deep_section(page_path: Path) -> str:
    """The ``## Deep agents`` section of an existing ``beyond.md``, to keep it as it was.

    A run without ``--deep`` says nothing about the deep agents, so regenerating the page from
    it must not drop what an earlier ``--deep`` run wrote. Returns ``""`` when the page or the
    section does not exist.
    """
    if not page_path.exists():
        return ""
    old = sections(page_path.read_text(encoding="utf-8"), level=2).get(DEEP_SECTION)
    return f"\n{old.rstrip()}\n" if old else ""


PAPER_TOTALS = {"R1": -468.0, "R2": 86.0, "R3": 230.0}
"""The total reward of the paper's own greedy agent of each run (§5.1-5.3)."""

CYCLE_CLAIMS = {6: "10/8", 8: "12/13/17"}
"""The claims whose first part is "the steady cycle is the paper's", and the cycle's name."""


def _share(x) -> str:
    """A share in [0, 1] as a whole percentage ("53%")."""
    return f"{100 * float(x):.0f}%"


def _verdict(claims: dict, cid: int, integ: str) -> str:
    return claims[cid]["measured"][integ]["verdict"]


def _optimum(config: dict, run: str) -> tuple[float, bool]:
    """The best total reward of ``run`` under paper-code (``cartpos.control.optimal``).

    With whether it is proven.
    """
    from cartpos.control.optimal import best_total_reward
    from cartpos.core.dynamics import CartParams

    c = config["runs"][run]
    params = CartParams(alpha=c["alpha"], beta=c["beta"], target=c["target"], dt=c["dt"])
    res = best_total_reward(params, "paper-code", c["reward"], voltages=c["voltages"],
                            steps=c["steps"])
    return float(res.value), bool(res.proven)


def findings(results: Path) -> str:
    """The README's "What it finds" list, its numbers cut from the run in ``results``.

    Reads ``claims.json`` (verdicts and shares), ``per_seed.csv`` (each seed's validation
    rollout) and ``config.json`` (the runs, to compute their optimum with
    ``cartpos.control.optimal``).
    """
    import pandas as pd

    claims = {c["id"]: c for c in json.loads((results / "claims.json").read_text("utf-8"))}
    config = json.loads((results / "config.json").read_text(encoding="utf-8"))
    seeds = pd.read_csv(results / "per_seed.csv")
    integs = list(dict.fromkeys(seeds["integrator"]))
    n = int(seeds["seed"].nunique())
    p_match = [i for i in integs
               if _verdict(claims, 1, i) == "holds" and _verdict(claims, 2, i) == "holds"]
    match = ("no integrator" if not p_match else
             f"`{p_match[0]}` and no other integrator" if len(p_match) == 1 else
             ", ".join(f"`{i}`" for i in p_match))
    out = [
        "- **The paper's figures come from two different physics.** Its text says forward Euler "
        "with dt = 0.2 s, and its P-controller figures (35 and 23 steps) match "
        f"{match}. Its Q-learning trajectories cannot come from `euler`. The 10/8 and 12/13/17 "
        "cycles and the 40 m/s first step arise only from an update whose velocity step omits "
        "dt, `v <- v + (alpha v + beta V)`, then `x <- x + dt v`. We call it `paper-code`. The "
        "paper compares an agent and a controller that ran on different physics."]
    if "paper-code" in integs:
        pc = seeds[seeds["integrator"] == "paper-code"]
        best, reach, flat, proven = [], [], [], True
        for run in ("R1", "R2", "R3"):
            value, ok = _optimum(config, run)
            proven &= ok
            rows = pc[pc["run"] == run]
            best.append(f"{run} {value:g}")
            reach.append(_share((rows["total_reward"] >= value - 1e-9).mean()))
            flat.append(_share((rows["steady_width"] == 0).mean()))
        cycles = " and ".join(
            f"{round(claims[c]['measured']['paper-code']['parts'][0]['fraction_holding'] * n)}"
            f" ({name})" for c, name in CYCLE_CLAIMS.items())
        lead = ("match or beat the paper's" if all(r != "0%" for r in reach)
                else "differ from the paper's")
        out.append(
            f"- **Under `paper-code` our agents {lead}.** The best totals over 50 steps are "
            f"{', '.join(best)} ({'proven' if proven else 'not all proven'} by "
            "`cartpos.control.optimal`; the paper's agents: "
            f"{', '.join(f'{v:g}' for v in PAPER_TOTALS.values())}). Our greedy agents reach "
            f"them on {reach[0]} (R1), {reach[1]} (R2) and {reach[2]} (R3) of {n} seeds, and "
            f"end at a single position (width 0) on {flat[0]}, {flat[1]} and {flat[2]}. The "
            f"published cycles appear on {cycles} of {n} seeds, and the claims built on them "
            "fail.")
    others = [i for i in integs if i != "paper-code"]
    if others:
        r3 = seeds[(seeds["run"] == "R3") & seeds["integrator"].isin(others)]
        steady = r3.groupby("integrator", sort=False)["has_steady"].mean()
        steady_text = ("no R3 agent reaches a steady state" if (steady == 0).all() else
                       "R3 agents reach a steady state on " + ", ".join(
                           f"{_share(v)} under `{k}`" for k, v in steady.items()) + " of seeds")
        beats = [i for i in others if _verdict(claims, 13, i) == "holds"]
        beat_text = ('"Q-learning beats the P-controller" does not hold' if not beats else
                     '"Q-learning beats the P-controller" holds only under ' +
                     ", ".join(f"`{i}`" for i in beats))
        out.append(
            f"- **Under {' and '.join(f'`{i}`' for i in others)}, tabular Q-learning on exact "
            f"positions fails.** Every position is new, the table never generalises, "
            f"{steady_text}, and {beat_text}.")
    report = sections((results / "report.md").read_text(encoding="utf-8"))
    steps = int(config["runs"]["R1"]["steps"])
    settled = (seeds[seeds["integrator"].isin(others)]
               .assign(settled=lambda d: d["settle_step"] < steps)
               .groupby(["integrator", "run"], sort=False)["settled"].mean())
    out.append(control_finding(report, settled))
    return "\n".join(out)


def tables(text: str) -> list[list[dict[str, str]]]:
    """Every Markdown table in ``text``, each as a list of rows ``{header: cell}``."""
    found, rows, head = [], [], None
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if head is None:
                head = cells
            elif not set("".join(cells)) <= set("-: "):
                rows.append(dict(zip(head, cells, strict=False)))
        elif head is not None:
            found.append(rows)
            rows, head = [], None
    return found


def _find_table(text: str, column: str, where: str) -> list[dict[str, str]]:
    for t in tables(text):
        if t and column in t[0]:
            return t
    raise SystemExit(f"generate.py: report.md has no table with a column {column!r} in {where}")


def control_finding(report: dict[str, str], settled) -> str:
    """The README's finding on classical control, from the Baselines and Beyond sections.

    ``settled`` is the share of Q-learning runs that settle within r ± 1 m before the horizon,
    per ``(integrator, run)`` of the integrators other than ``paper-code``.
    """
    base = report["Baselines: the best achievable under each integrator"]
    fewest = {r["integrator"]: r["within r ± 1 m"]
              for r in _find_table(base, "within r ± 1 m", "the Baselines section")}
    lqr = {r["integrator"]: r["settle step"]
           for r in _find_table(base, "controller", "the Baselines section")
           if r["controller"] == "lqr"}
    early = all(lqr.get(i) == fewest[i] for i in fewest)
    steps: dict[str, list[str]] = {}
    for integ, k in lqr.items():
        steps.setdefault(k, []).append(f"`{integ}`")
    when = ", ".join(f"step {k} under {' and '.join(v)}" for k, v in steps.items())
    lead = ("as early as the proven optimum allows under every integrator" if early else
            "but not always as early as the proven optimum allows")
    some = [f"{_share(v)} of the {run} agents under `{integ}`"
            for (integ, run), v in settled.items() if v > 0]
    names = " or ".join(f"`{i}`" for i in dict.fromkeys(k[0] for k in settled.index))
    agents = ("" if settled.empty else
              f", where no Q-learning agent under {names} ever settles" if not some else
              f", where of the Q-learning agents under {names} only {', '.join(some)} settle")
    text = ("- **Classical control does better than the paper says.** A discrete LQR stays "
            f"within r ± 1 m {lead} (from {when}){agents} "
            "([baselines.md](docs/baselines.md)).")
    beyond = report.get("Beyond the paper", "")
    grid = re.search(r"(\d+) x (\d+) grid", beyond)
    if grid:
        shares = _find_table(beyond, "share of grid that settles", "the Beyond section")
        tab = [r for r in shares if r["agent"].startswith("R3 tabular")]
        classic = [r for r in shares if not r["agent"].startswith("R3 tabular")]
        nominal_only = all(r["settles at nominal"] == "yes" and
                           float(r["share of grid that settles"].rstrip("%")) * int(grid[1])
                           * int(grid[2]) <= 100.5 for r in tab)
        all_settle = all(r["share of grid that settles"] == "100.0%" for r in classic)
        text += (f" The learned R3 table settles "
                 f"{'only on the nominal cart' if nominal_only else 'on some carts'} of a "
                 f"{grid[1]} x {grid[2]} grid of carts around it; P, PD and LQR settle on "
                 f"{'all of them' if all_settle else 'most of them'} "
                 "([beyond.md](docs/beyond.md)).")
    return text


INSTALL_SIZES = ROOT / "benchmarks" / "install_sizes.json"
"""The last output of ``python benchmarks/install_size.py --json``, behind the README's block."""


def index_name(index: str) -> str:
    """The package index of an install-size record, in words: ``"PyPI"``, never a web host.

    A record of pip's default index says ``PyPI``; one made with ``--index URL`` is named
    "another index" (its address is the record's, not the page's).
    """
    return "PyPI" if index == "PyPI" else "another index (install_size.py --index)"


def install_sizes(path: Path = INSTALL_SIZES) -> str:
    """The README's install-size table, from ``benchmarks/install_size.py --json`` output."""
    rec = json.loads(Path(path).read_text(encoding="utf-8"))
    lines = [f"Resolved on {rec['date']} against {index_name(rec['index'])} for Python "
             f"{rec['python']} on "
             f"{rec['platform']}:", "",
             "| install | packages | download | heaviest |", "|---|---|---|---|"]
    for t in rec["targets"]:
        heavy = ", ".join(f"{name} {size / 1e6:.0f} MB" for name, size in t["heaviest"][:3])
        lines.append(f"| `pip install '{t['target']}'` | {t['packages']} | "
                     f"{t['bytes'] / 1e9:.2f} GB | {heavy} |")
    return "\n".join(lines)


def shipped_studies_list() -> str:
    """docs/studies.md's list of shipped studies: one line each, name and title, from the folder."""
    from cartpos.study.spec import shipped_titles

    return "\n".join(f"- `{name}`: {title}" for name, title in shipped_titles().items())


def shipped_studies_names() -> str:
    """The README's list of shipped studies: their names, from the folder."""
    from cartpos.study.spec import shipped_titles

    return ", ".join(f"`{name}`" for name in shipped_titles()) + "."


LISTS: dict[str, tuple[str, dict[str, object]]] = {
    "README.md": ("README.md", {"shipped-studies-names": shipped_studies_names}),
    "studies.md": ("docs/studies.md", {"shipped-studies": shipped_studies_list}),
}
"""Blocks generated from the code, not from a run: page -> (path, block name -> renderer)."""


def write_lists(root: Path = ROOT) -> list[Path]:
    """Rewrite every block of :data:`LISTS` under ``root``; returns the pages written."""
    written = []
    for path, blocks in LISTS.values():
        page_path = Path(root) / path
        text = page_path.read_text(encoding="utf-8")
        for name, render in blocks.items():
            text = replace_block(text, name, render())
        page_path.write_text(text, encoding="utf-8")
        written.append(page_path)
    return written


def forensics_page(store: Path, study: str | Path | None = None,
                   commit: str | None = None) -> tuple[str, dict[int, str]]:
    """``docs/forensics.md`` from the forensics study's store, and the claims' variant lines."""
    from cartpos.report.claims import HOLD_FRACTION, PARTLY_FRACTION
    from cartpos.report.forensics import STUDY_NAME, claim_lines, load_results, render

    spec, results, n = load_results(store, study or STUDY_NAME)
    seeds = spec.seeds
    commit = commit or _commit()
    note = (f"Generated by `python docs/generate.py --forensics STORE --forensics-only` from "
            f"`cartpos study run {STUDY_NAME}` ({n} runs: {len(spec.cells)} cells of seeds "
            f"{seeds.start}-{seeds.stop - 1}, commit `{commit}`). Every number "
            "below comes from that store; rerun both commands to check it.")
    source = (f"its own store: `cartpos study run {STUDY_NAME}`, {n} runs on seeds "
              f"{seeds.start}-{seeds.stop - 1}, commit `{commit}`")
    return (render(results, note, HOLD_FRACTION, PARTLY_FRACTION),
            claim_lines(results, PARTLY_FRACTION, source, HOLD_FRACTION))


VARIANT_LINE = "Best-matching implementation variant"
"""How each claim's line from the forensics study starts (see :func:`add_claim_lines`)."""

OWN_LINES = f", except the lines \"{VARIANT_LINE}\", which name their own"
"""What the claims page's provenance adds when it holds the forensics study's lines."""


def kept_variant_lines(page_path: Path) -> dict[int, str]:
    """The forensics lines of an existing claims page, by claim id, to keep them as they were."""
    if not page_path.exists():
        return {}
    out, current = {}, None
    for line in page_path.read_text(encoding="utf-8").splitlines():
        m = re.match(r"#### (\d+)\. ", line)
        if m or line.startswith("## "):
            current = int(m.group(1)) if m else None
        elif current is not None and line.startswith(VARIANT_LINE):
            out[current] = line
    return out


def add_claim_lines(text: str, lines: dict[int, str]) -> str:
    """Put ``lines[id]`` at the end of claim ``id``'s details in the claims page."""
    out: list[str] = []
    current = None

    def flush() -> None:
        if current in lines:
            while out and not out[-1].strip():
                out.pop()
            out.extend(["", lines[current], ""])

    for line in text.splitlines():
        if line.startswith("#### ") or line.startswith("## "):
            flush()
            m = re.match(r"#### (\d+)\. ", line)
            current = int(m.group(1)) if m else None
        out.append(line)
    flush()
    return "\n".join(out).rstrip() + "\n"


def forensics_only(store: Path, study: str | Path | None = None, commit: str | None = None,
                   root: Path = ROOT) -> list[Path]:
    """Write ``docs/forensics.md`` and the claims page's variant lines, and nothing else.

    The claims page keeps every other line as it is: its old variant lines are replaced by
    the new ones, and its provenance sentence says that those lines name their own store.
    """
    ftext, lines = forensics_page(Path(store), study, commit)
    docs = Path(root) / "docs"
    (docs / "forensics.md").write_text(ftext, encoding="utf-8")
    claims = docs / "claims.md"
    kept = [line for line in claims.read_text(encoding="utf-8").splitlines()
            if not line.startswith(VARIANT_LINE)]
    head = "Every number below comes from that run"
    kept = [line.replace(head + ";", head + OWN_LINES + ";", 1)
            if line.startswith("Generated by ") and OWN_LINES not in line else line
            for line in kept]
    claims.write_text(add_claim_lines("\n".join(kept), lines), encoding="utf-8")
    return [docs / "forensics.md", claims]


def generate(results: Path, deep: Path | None = None, root: Path = ROOT,
             deep_commit: str | None = None, commit: str | None = None,
             install: Path | None = None, forensics: Path | None = None,
             forensics_study: Path | None = None) -> list[Path]:
    """Write the generated blocks and pages under ``root`` from the run in ``results``.

    ``commit`` and ``deep_commit`` name the commits the runs were made at (default: this
    checkout's ``HEAD``). ``install`` (output of ``benchmarks/install_size.py --json``)
    rewrites the README's install-size block; without it the block is left as it is.
    ``forensics``: the store of ``cartpos study run forensics`` (study file
    ``forensics_study``, default the shipped one) adds ``docs/forensics.md`` and the claims'
    variant lines.
    """
    results, docs = Path(results), Path(root) / "docs"
    report = sections((results / "report.md").read_text(encoding="utf-8"))
    note = provenance(results, "cartpos reproduce", commit)
    written = []
    variant_lines: dict[int, str] = {}
    if forensics is not None:
        ftext, variant_lines = forensics_page(Path(forensics), forensics_study, commit)
        (docs / "forensics.md").write_text(ftext, encoding="utf-8")
        written.append(docs / "forensics.md")
    else:  # a run without the forensics store says nothing of it: keep the page's lines
        variant_lines = kept_variant_lines(docs / "claims.md")
    for name, (title, names) in PAGES.items():
        here = note
        if name == "claims.md" and variant_lines:  # those lines name their own store
            here = provenance(results, "cartpos reproduce", commit, OWN_LINES)
        text = page(title, names, report, results, here, docs)
        if name == "beyond.md" and deep is None:
            text += kept_deep_section(docs / name)
        if name == "claims.md" and variant_lines:
            text = add_claim_lines(text, variant_lines)
        if name == "beyond.md" and deep is not None:
            deep_report = sections((Path(deep) / "report.md").read_text(encoding="utf-8"))
            sub = sections(deep_report["Beyond the paper"], level=3)
            if DEEP_SECTION not in sub:
                raise SystemExit(f"generate.py: {deep}/report.md has no '{DEEP_SECTION}'")
            head, _, body = sub[DEEP_SECTION].partition("\n")
            text += (f"\n{head.replace('### ', '## ', 1)}\n\n"
                     f"{deep_provenance(Path(deep), deep_commit)}\n{body.rstrip()}\n")
        (docs / name).write_text(text, encoding="utf-8")
        written.append(docs / name)
    readme = Path(root) / "README.md"
    text = readme.read_text(encoding="utf-8")
    text = replace_block(text, "claims", claims_table(report))
    if resumed(results):  # a resumed run's time is not what a run costs: keep the old one
        sys.stderr.write(f"generate.py: {results} was a resumed run; the README's run time "
                         "is kept as it was (rerun into a fresh --out to measure it)\n")
    else:
        text = replace_block(text, "run-time", run_time(results))
    text = replace_block(text, "findings", findings(results))
    if install is not None:
        text = replace_block(text, "install-size", install_sizes(install))
    readme.write_text(text, encoding="utf-8")
    written.append(readme)
    written += [p for p in write_lists(root) if p not in written]
    written += benchmark_blocks(root)
    return written


STUDY_SECTIONS_SKIPPED = ("Files",)
"""Sections of a study report left out of its docs page (they name the run's own files)."""


def _best_group(v: dict) -> str | None:
    """"best: A, B (IQM ...); detectably behind: C" for one criterion in one place."""
    sign = 1.0 if v["lower_is_better"] else -1.0  # ranked by the IQM it prints
    rank = sorted((r for r in v["ranking"] if r["iqm"]["value"] is not None),
                  key=lambda r: sign * r["iqm"]["value"])
    if len(rank) < 2:
        return None
    top = rank[0]["arm"]
    behind_top = {p["worse"] for p in v["pairs"] if p["better"] == top and p["detectable"]}
    best = [r for r in rank if r["arm"] not in behind_top]
    behind = [r["arm"] for r in rank if r["arm"] in behind_top]
    if not behind:
        return None
    names = ", ".join(f"{r['arm']} ({r['iqm']['value']:.3g})" for r in best)
    return f"best {names}; detectably behind: {', '.join(behind)}"


def _pair_words(v: dict, shaped: str, base: str) -> str | None:
    """How ``shaped`` fares against ``base`` in the verdict ``v``, in words."""
    for p in v["pairs"]:
        if {p["better"], p["worse"]} != {shaped, base}:
            continue
        q = p["p"]
        ci = ("" if q["low"] is None or q["low"] == q["high"] == q["value"]
              else f" [{q['low']:.2f}, {q['high']:.2f}]")
        if p["exact"] and not p["detectable"]:
            return "the same (every run of both scores the same)"
        if not p["detectable"]:
            return f"no detectable difference (P = {q['value']:.2f}{ci})"
        word = "better" if p["better"] == shaped else "worse"
        return f"{word} (P({p['better']} better) = {q['value']:.2f}{ci})"
    return None


def _shaping_lines(res: dict) -> list[str]:
    """Each arm named ``"<base> + <shaping>"`` against its base arm, per stratum."""
    arms = [a["arm"] for a in res["per_stratum"][0]["arms"]] if res["per_stratum"] else []
    out = []
    for shaped in arms:
        base = shaped.split(" + ")[0]
        if " + " not in shaped or base not in arms:
            continue
        parts = []
        for s in res["per_stratum"]:
            words = _pair_words(s["verdict"]["total_reward_normalized"], shaped, base)
            if words:
                parts.append(f"{words} under {s['name']}")
        if parts:
            out.append(f"- {shaped} against {base}, on the normalized greedy return: "
                       + "; ".join(parts) + ".")
    return out


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def _binned_note(res: dict) -> str | None:
    """Which arms key the Q-table by bins, and why (from their configs), if any do."""
    from cartpos.core.keying import parse_keying

    arms = {}
    for s in res["per_stratum"]:
        for a in s["arms"]:
            cfg = a["config"]
            m = re.search(r"state=(bins:[0-9.]+(?:,[0-9.]+)?)", cfg)
            if m and a["arm"] not in arms:
                k = parse_keying(m.group(1), "position-velocity"
                                 if "position-velocity" in cfg else "position")
                widths = f"{k.width:g} m" + (f" and {k.vwidth:g} m/s" if k.use_velocity
                                             else "")
                arms[a["arm"]] = (m.group(1), widths, k.use_velocity)
    if not arms:
        return None
    spec, widths, use_v = next(iter(arms.values()))  # the first binned arm's keying
    what = "position and velocity" if use_v else "position"
    return (f"- {', '.join(arms)} key the Q-table by bins of {what} (`state = \"{spec}\"`: "
            f"{widths}): under euler the exact float positions never repeat, so an exact "
            "Q-table (the paper's) never meets a state twice and no tabular agent learns; "
            "binned states repeat, and under the paper's own physics the scorecard then ranks "
            "controllers that were learnt.")


def _task_lines(res: dict) -> list[str]:
    """Per stratum, the scorecard in words: the crash sentence, or who is best on the task."""
    from cartpos.report import scorecard

    out = []
    for s in res["per_stratum"]:
        sc = s.get("scorecard")
        if not sc or not sc["arms"]:
            continue
        where = f"Under {s['name']}" if s["stratum"] else "Over all runs"
        lv = sc["leaving"]
        if lv["all"]:
            out.append("- " + scorecard.leave_sentence(where, lv))
            continue
        parts = []
        for name in scorecard.RANKED:
            best, behind = scorecard.best_group(sc["arms"], name, sc["verdict"].get(name))
            label = res["task"]["criteria"][name]["label"]
            vals = ", ".join(f"{a} ({scorecard._value(name, sc['arms'][a][name]['value'])})"
                             for a in best)
            text = f"on {label}, best {vals}"
            if behind:
                text += f"; detectably behind: {', '.join(behind)}"
            parts.append(text)
        line = f"- {where}: " + "; ".join(parts) + "."
        if lv["arms_all"]:
            line += " Every greedy rollout of " + ", ".join(lv["arms_all"]) + " leaves the track."
        flagged = [a for a in sc["arms"] if sc["flags"][a]]
        if flagged:
            line += (" No better than an open-loop policy (a constant voltage) on at least one "
                     "task criterion: " + ", ".join(flagged) + ".")
        out.append(line)
    return out


def study_lede(res: dict) -> str:
    """What the study shows, in a few generated sentences (from its ``report.json``)."""
    lines = ["## What it shows", "",
             "Generated from the report below. First the task (bring the cart to r and keep "
             "it there), judged on criteria every run has whatever its reward: per stratum, "
             "the arms no other arm beats detectably (their statistic in parentheses) and "
             "those behind them; then how well each arm optimizes its own reward, which is "
             "not the task.", ""]
    lines += _task_lines(res)
    note = _binned_note(res)
    if note:
        lines.append(note)
    tagg = res.get("aggregate_task", {})
    v = tagg.get("verdict", {}).get("task_distance_normalized")
    if v and len(res["per_stratum"]) > 1:
        text = _best_group(v)
        if text:
            lines.append("- Across strata, on the mean distance to r normalized between the "
                         f"random policy (0) and the best reference policy (1): {text}.")
    lines += ["", "How well each arm optimizes its own reward (normalized between the random "
              "policy and the optimum of that reward; not the task):", ""]
    metrics = [m for m in res["metrics"] if m["key"] in res["per_stratum"][0]["verdict"]] \
        if res["per_stratum"] else []
    for s in res["per_stratum"]:
        parts, alike = [], []
        for m in metrics:
            text = _best_group(s["verdict"][m["key"]])
            if text is None:
                alike.append(m["label"])
            else:
                parts.append(f"on {m['label']}, {text}")
        if alike:
            parts.append(f"no arm is detectably behind the best on {', '.join(alike)}")
        lines.append(f"- Under {s['name']}: " + "; ".join(parts) + ".")
    lines += _shaping_lines(res)
    agg = res["aggregate_normalized"]
    v = agg["verdict"].get("total_reward_normalized")
    if v and len(res["per_stratum"]) > 1:
        text = _best_group(v)
        if text:
            lines.append("- Across strata, on the greedy return normalized between the random "
                         f"policy (0) and the optimum (1): {text}.")
    if agg["left_out"]:
        lines.append(f"- Left out of the normalized aggregates: {'; '.join(agg['left_out'])}.")
    return "\n".join(lines) + "\n"


def study_page(report_dir: Path, root: Path = ROOT, commit: str | None = None) -> Path:
    """Write ``docs/<study>.md`` from a ``cartpos study report`` folder; return its path.

    The page: the report's title, where it comes from, generated sentences of what it shows,
    then every section of ``report.md`` but :data:`STUDY_SECTIONS_SKIPPED`, its figures copied
    to ``docs/img/<study>-*.png``.
    """
    report_dir, docs = Path(report_dir), Path(root) / "docs"
    res = json.loads((report_dir / "report.json").read_text(encoding="utf-8"))
    md = (report_dir / "report.md").read_text(encoding="utf-8")
    name = res["study"]
    title = md.splitlines()[0].lstrip("# ").strip()
    secs = sections(md)
    seeds = f"{res['seeds'][0]}:{res['seeds'][1]}"
    note = (f"Generated by `python docs/generate.py --study-report` from `cartpos study run "
            f"{name}` and `cartpos study report {name}` ({res['runs']['done']} runs, seeds "
            f"{seeds}, commit `{commit or _commit()}`). Every number below comes from that "
            "run's store; rerun the three commands to check it (the study file is "
            f"`studies/{name}.toml`).")
    img = docs / "img"

    def swap(m: re.Match) -> str:
        src = report_dir / m.group(2)
        dest = img / f"{name}-{src.name}"
        img.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest)
        return f"![{m.group(1)}](img/{dest.name})"

    body = "\n".join(re.sub(r"!\[([^\]]*)\]\((figures/[^)]+\.png)\)", swap, _demote_links(t))
                     for k, t in secs.items() if k not in STUDY_SECTIONS_SKIPPED)
    strata = ", ".join(res["strata"]) or "none"
    intro = (f"{res['runs']['done']} of {res['runs']['total']} runs, seeds {seeds}; strata: "
             f"{strata}. Intervals are 95% bootstrap intervals ({res['n_boot']} resamples "
             "drawn by `cartpos.analysis.stats.resample_distribution`, bit for bit those of "
             "`scipy.stats.bootstrap`; a pair's at its Holm level, with more), shares' are "
             "Clopper-Pearson intervals; [studies.md](studies.md#the-comparison-report) says how "
             "each number is made.")
    path = docs / f"{name}.md"
    path.write_text(f"# {title}\n\n{note}\n\n{intro}\n\n{study_lede(res)}\n{body}".rstrip()
                    + "\n", encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python docs/generate.py [RESULTS] [--deep DIR] [--study-report DIR]``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, nargs="?", default=None,
                   help="output folder of `cartpos reproduce`")
    p.add_argument("--deep", type=Path, default=None,
                   help="output folder of `cartpos reproduce --deep` (adds the deep agents)")
    p.add_argument("--commit", default=None,
                   help="the commit the run was made at (default: this checkout's)")
    p.add_argument("--install-sizes", type=Path, default=None, metavar="JSON",
                   help="output of `benchmarks/install_size.py --json`: rewrite the README's "
                        "install-size block from it")
    p.add_argument("--deep-commit", default=None,
                   help="the commit the --deep run was made at (default: this checkout's)")
    p.add_argument("--study-report", type=Path, default=None, metavar="DIR",
                   help="output folder of `cartpos study report`: writes docs/<study>.md "
                        "(and nothing else unless RESULTS is given)")
    p.add_argument("--forensics", type=Path, default=None,
                   help="store of `cartpos study run forensics` (adds docs/forensics.md)")
    p.add_argument("--benchmarks", action="store_true",
                   help="rewrite every block generated from a benchmark record (README, "
                        "DEVELOPERS.md, docs/) and nothing else unless RESULTS is given")
    p.add_argument("--forensics-study", type=Path, default=None,
                   help="the study file of that store (default: the shipped forensics study)")
    p.add_argument("--forensics-only", action="store_true",
                   help="with --forensics: write docs/forensics.md and the claims page's "
                        "variant lines only (needs no RESULTS)")
    p.add_argument("--lists", action="store_true",
                   help="rewrite the lists generated from the code (the shipped studies in "
                        "README.md and docs/studies.md); needs no run")
    args = p.parse_args(argv)
    if args.forensics_only:
        if args.forensics is None or args.results is not None:
            p.error("--forensics-only needs --forensics STORE and no RESULTS")
        if not args.forensics.is_file():
            sys.stderr.write(f"generate.py: --forensics {args.forensics}: no such store\n")
            return 2
        for path in forensics_only(args.forensics, args.forensics_study, args.commit):
            print(f"wrote {path.relative_to(ROOT)}")
        return 0
    if (args.lists and args.results is None and args.study_report is None
            and not args.benchmarks):
        for path in write_lists():
            print(path.relative_to(ROOT))
        return 0
    if args.results is None and args.study_report is None and not args.benchmarks:
        p.error("give RESULTS (a `cartpos reproduce` folder), --study-report DIR, "
                "--benchmarks, or several")
    if args.results is None and (args.deep is not None or args.forensics is not None):
        p.error("--deep and --forensics need RESULTS")
    if args.forensics is not None and not args.forensics.is_file():
        sys.stderr.write(f"generate.py: --forensics {args.forensics}: no such store\n")
        return 2
    for folder in (args.results, args.deep):
        if folder is not None and not (folder / "report.md").exists():
            sys.stderr.write(f"generate.py: {folder} holds no report.md of cartpos reproduce\n")
            return 2
    if args.study_report is not None and not (args.study_report / "report.json").exists():
        sys.stderr.write(f"generate.py: {args.study_report} holds no report.json of "
                         "cartpos study report\n")
        return 2
    paths = []
    if args.results is not None:
        paths += generate(args.results, args.deep, deep_commit=args.deep_commit,
                          commit=args.commit, install=args.install_sizes,
                          forensics=args.forensics, forensics_study=args.forensics_study)
    if args.study_report is not None:
        paths.append(study_page(args.study_report, commit=args.commit))
    if args.benchmarks and args.results is None:
        paths += benchmark_blocks()
    for path in paths:
        print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
