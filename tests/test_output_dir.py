"""Output folders: one atomic switch from the old set to the new, user files kept, one writer.

The kill tests interrupt the final commit of :func:`cartpos.infra.io.output_dir` at every file
system step it takes (each rename, replace, symlink, link, mkdir, unlink, rmdir, including those
of the atomic writes and tree removals inside it), once by an exception and once by ending the
process on the spot (``os._exit`` in a forked child, as ``SIGKILL`` would), and check that the
folder then shows the complete old set or the complete new set, and that the next run leaves no
staging, temporary or dangling entry behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.infra import io
from cartpos.infra.io import AREA, claim_output, output_dir, write_text
from cartpos.infra.locks import BusyError

OLD = {"a.txt": "old a", "run.json": "old run", "figures/1.png": "old 1", "figures/2.png": "old 2"}
NEW = {"b.txt": "new b", "runs.json": "new runs", "figures/1.png": "new 1"}
NEXT = {"c.txt": "next c", "figures/3.png": "next 3"}
USER = {"notes.txt": "mine", "figures/mine.png": "my figure"}

STEPS = ("replace", "rename", "symlink", "link", "mkdir", "unlink", "rmdir")
"""The ``os`` functions a commit calls: each call is one step at which it can be interrupted."""


def write_set(stage: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        write_text(stage / rel, text)


def commit(out: Path, files: dict[str, str]) -> None:
    with output_dir(out) as stage:
        write_set(stage, files)


def visible(out: Path) -> dict[str, str]:
    """Every file a reader of ``out`` sees (through the symlinks), outside cartpos's area."""
    seen = {}
    for dirpath, dirnames, filenames in os.walk(out, followlinks=True):
        rel = Path(dirpath).relative_to(out)
        if rel == Path("."):
            dirnames[:] = [d for d in dirnames if d != AREA]
        for name in filenames:
            path = Path(dirpath) / name
            if path.exists():  # a dangling link is, to a reader, no file at all
                seen[(rel / name).as_posix()] = path.read_bytes().decode("utf-8", "replace")
    return seen


def assert_clean(out: Path) -> None:
    """Only the committed version and its pointer in the area; no temporaries, no dead links."""
    area = sorted(p.name for p in (out / AREA).iterdir())
    assert len(area) == 2 and area[0] == "current", area
    for p in out.iterdir():
        assert not p.name.endswith(".tmp") and not p.name.startswith(".staging"), p
        assert p.exists(), f"dangling {p}"


def old_folder(out: Path) -> None:
    commit(out, OLD)
    write_set(out, USER)  # the user's files, at the top and inside figures/
    assert visible(out) == {**OLD, **USER}


class Interrupt(BaseException):
    """Stands for an interruption at one step (not an Exception: nothing may swallow it)."""


def interrupt_at(monkeypatch, k: int, action) -> list[str]:
    """Make the ``k``-th step call ``action``; return the log of the steps taken."""
    log: list[str] = []
    for name in STEPS:
        real = getattr(os, name)

        def step(*args, _real=real, _name=name, **kwargs):
            log.append(_name)
            if len(log) == k:
                action()
            return _real(*args, **kwargs)

        monkeypatch.setattr(os, name, step)
    return log


def count_steps(tmp_path, monkeypatch) -> int:
    out = tmp_path / "count"
    old_folder(out)
    with monkeypatch.context() as m, output_dir(out) as stage:
        write_set(stage, NEW)
        log = interrupt_at(m, 0, lambda: None)  # count the commit's steps only
    assert visible(out) == {**NEW, **USER}
    return len(log)


def test_commit_switches_sets_and_keeps_user_files(tmp_path):
    out = tmp_path / "out"
    old_folder(out)
    commit(out, NEW)
    assert visible(out) == {**NEW, **USER}  # run.json and a.txt of the old set are gone
    assert not os.path.lexists(out / "run.json")
    assert_clean(out)
    assert io.committed_files(out) == sorted(["b.txt", "runs.json", "figures", "figures/1.png"])
    commit(out, NEXT)
    assert visible(out) == {**NEXT, **USER}
    assert_clean(out)


def test_interrupting_the_commit_at_every_step(tmp_path, monkeypatch):
    n = count_steps(tmp_path, monkeypatch)
    assert n >= 10
    outcomes = set()
    for k in range(1, n + 1):
        out = tmp_path / f"k{k}"
        old_folder(out)

        def stop():
            raise Interrupt

        with pytest.raises(Interrupt), monkeypatch.context() as m, output_dir(out) as stage:
            write_set(stage, NEW)
            interrupt_at(m, k, stop)
        seen = visible(out)
        assert seen in ({**OLD, **USER}, {**NEW, **USER}), (k, seen)
        outcomes.add("new" if seen == {**NEW, **USER} else "old")
        commit(out, NEXT)  # the next run
        assert visible(out) == {**NEXT, **USER}, k
        assert_clean(out)
    assert outcomes == {"old", "new"}  # interrupted before and after the switch


@pytest.mark.slow
def test_killing_the_process_at_every_step_of_the_commit(tmp_path, monkeypatch):
    n = count_steps(tmp_path, monkeypatch)
    outcomes = set()
    for k in range(1, n + 1):
        out = tmp_path / f"k{k}"
        old_folder(out)
        pid = os.fork()
        if pid == 0:  # the child dies at step k, running no clean-up at all
            try:
                with output_dir(out) as stage:
                    write_set(stage, NEW)
                    interrupt_at(monkeypatch, k, lambda: os._exit(137))
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 137, k
        seen = visible(out)
        assert seen in ({**OLD, **USER}, {**NEW, **USER}), (k, seen)
        outcomes.add("new" if seen == {**NEW, **USER} else "old")
        commit(out, NEXT)
        assert visible(out) == {**NEXT, **USER}, k
        assert_clean(out)
    assert outcomes == {"old", "new"}


def test_leftovers_of_dead_runs_are_removed_by_the_next_run(tmp_path):
    out = tmp_path / "out"
    old_folder(out)
    (out / AREA / ".staging-deadbeef").mkdir()
    write_text(out / AREA / ".staging-deadbeef" / "big.csv", "x" * 1000)
    (out / ".staging-oldstyle").mkdir()  # left by cartpos before this layout
    (out / ".run.json.abcd1234.tmp").write_text("half")
    os.symlink(f"{AREA}/current/gone.csv", out / "gone.csv")
    (out / ".hidden-of-mine.txt").write_text("kept")
    with claim_output(out):
        pass
    assert visible(out) == {**OLD, **USER, ".hidden-of-mine.txt": "kept"}
    assert_clean(out)


def test_a_failed_run_removes_the_folder_it_created(tmp_path):
    out = tmp_path / "new" / "deeper"
    with pytest.raises(RuntimeError), output_dir(out) as stage:
        write_text(stage / "a.txt", "half")
        raise RuntimeError("boom")
    assert not (tmp_path / "new").exists()
    existing = tmp_path / "existing"
    existing.mkdir()
    with pytest.raises(RuntimeError), claim_output(existing):
        raise RuntimeError("boom")
    assert existing.is_dir() and not list(existing.iterdir())


def test_a_folder_from_before_this_layout_is_refused_then_taken_over_with_force(tmp_path):
    out = tmp_path / "legacy"
    before = {"run.json": "legacy run", "figures/1.png": "legacy 1",
              "figures/mine.png": "my figure", "notes.txt": "mine"}
    write_set(out, before)
    # figures/1.png may be the user's (nothing says it is cartpos's): never replaced unasked
    with pytest.raises(io.OutputConflictError, match=r"holds 'figures/1.png', which cartpos "
                                                     r"did not write.*--force"):
        commit(out, NEW)
    assert visible(out) == before and not (out / AREA).exists()
    with output_dir(out, force=True) as stage:
        write_set(stage, NEW)
    # with force figures/1.png is replaced by this run's; run.json (not written) stays, and
    # the user's figure is carried into the new figures/
    assert visible(out) == {**NEW, "run.json": "legacy run", **USER}
    assert_clean(out)


def test_a_users_file_of_a_name_the_set_writes_is_kept(tmp_path):
    out = tmp_path / "out"
    commit(out, OLD)
    write_set(out, {"figures/1b.png": "mine"})   # inside cartpos's folder, a new name
    (out / "b.txt").write_text("my b")           # at the top, a name NEW writes
    with pytest.raises(io.OutputConflictError, match=r"holds 'b.txt', which cartpos did not"):
        commit(out, NEW)
    assert visible(out) == {**OLD, "figures/1b.png": "mine", "b.txt": "my b"}
    (out / "b.txt").unlink()
    (out / ".cartpos" / "current" / "figures" / "9.png").write_text("my 9")
    with pytest.raises(io.OutputConflictError, match=r"holds 'figures/9.png'"):
        commit(out, {**NEW, "figures/9.png": "new 9"})
    commit(out, NEW)  # no clash: the user's figures are carried over
    assert visible(out) == {**NEW, "figures/1b.png": "mine", "figures/9.png": "my 9"}
    with claim_output(out, ("notes.txt", "figures")):
        pass  # no file of those names: the claim is made
    (out / "notes.txt").write_text("mine")
    with pytest.raises(io.OutputConflictError, match=r"holds 'notes.txt'"), \
            claim_output(out, ("notes.txt", "figures")):
        pytest.fail("the claim must refuse before the work")
    with claim_output(out, ("notes.txt",), force=True), output_dir(out) as stage:
        write_set(stage, {"notes.txt": "ours now"})
    assert visible(out)["notes.txt"] == "ours now"


def test_train_never_leaves_one_runs_files_beside_anothers(tmp_path, capsys):
    out = tmp_path / "out"
    tiny = ["--samples", "2", "--rounds", "2", "--steps", "5", "--n-train", "10",
            "--engine", "reference", "--no-progress", "--out", str(out)]
    assert main(["train", "--seed", "1", *tiny]) == 0
    (out / "notes.txt").write_text("mine")
    assert main(["train", "--seeds", "0:2", *tiny]) == 0
    names = sorted(p.name for p in out.iterdir()
                   if not p.name.startswith((".", "runs.sqlite")))  # the store is kept
    assert names == ["greedy.csv", "learning_curves.csv", "notes.txt", "runs.csv", "runs.json"]
    assert main(["train", "--seed", "1", *tiny]) == 0
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith((".", "runs.sqlite")))
    assert names == ["notes.txt", "qtable.npz", "rounds.csv", "run.json", "trajectories.csv"]
    assert (out / "runs.sqlite").is_file()
    capsys.readouterr()


# ---------------------------------------------------------------------- two writers
HOLDER = """
import sys
from cartpos.infra.io import output_dir, write_text
with output_dir(sys.argv[1]) as stage:
    write_text(stage / "held.txt", "holder")
    print("ready", flush=True)
    sys.stdin.readline()
"""


def _env() -> dict:
    src = str(Path(__file__).resolve().parents[1] / "src")
    return {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_a_second_writer_is_refused_with_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    old_folder(out)
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert holder.stdout.readline().strip() == "ready"
        code = main(["train", "--seed", "0", "--samples", "2", "--rounds", "2", "--steps", "5",
                     "--no-progress", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1
        assert f"output folder {str(out)!r} is in use by another cartpos process " \
               f"(pid {holder.pid})" in err
        with pytest.raises(BusyError, match="in use"), output_dir(out):
            pass
        assert visible(out) == {**OLD, **USER}  # the refused writers changed nothing
    finally:
        holder.communicate("go\n", timeout=60)
    assert holder.returncode == 0
    assert visible(out) == {"held.txt": "holder", **USER}
    commit(out, NEW)  # the folder is free again
    assert visible(out) == {**NEW, **USER}


def test_a_folder_made_meanwhile_by_another_process_is_not_ours(tmp_path, monkeypatch):
    out = tmp_path / "out"
    real_mkdir = os.mkdir

    def racing_mkdir(path, *args, **kwargs):  # the other process wins the race to create it
        real_mkdir(path, *args, **kwargs)
        raise FileExistsError(17, "File exists", str(path))

    monkeypatch.setattr(io.os, "mkdir", racing_mkdir)
    with pytest.raises(RuntimeError, match="the run fails"), claim_output(out):
        raise RuntimeError("the run fails")
    assert out.is_dir()  # not created by this claim, so not removed by its failure


@pytest.mark.slow
def test_two_concurrent_train_commands_on_one_out(tmp_path):
    out = tmp_path / "out"
    cmds = [[sys.executable, "-m", "cartpos.cli.main", "train", "--seeds", f"{a}:{a + 3}",
             "--samples", "3", "--rounds", "3", "--steps", "10", "--no-progress",
             "--engine", "reference", "--out", str(out)] for a in (0, 100)]
    procs = [subprocess.Popen(c, stderr=subprocess.PIPE, text=True, env=_env()) for c in cmds]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes in ([0, 0], [0, 2]), results
    for code, err in results:
        if code == 2:
            assert "is in use by another cartpos process" in err and err.count("\n") == 1
    runs = (out / "runs.csv").read_text().splitlines()
    seeds = {line.split(",")[0] for line in runs[1:]}
    assert seeds in ({"0", "1", "2"}, {"100", "101", "102"})  # one writer's complete set
    assert '"first": ' + min(seeds, key=int) in (out / "runs.json").read_text()
    assert_clean(out)


# ---------------------------------------------------------------------- signals
def holds(pid: int, folder: Path) -> bool:
    """Whether process ``pid`` has ``folder`` open (the lock of a claimed output folder)."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}") == str(folder):
                return True
        except OSError:
            continue
    return False


LONG_TRAIN = ["train", "--seed", "0", "--samples", "3000", "--engine", "reference",
              "--no-progress"]
"""A training run of many seconds, to be interrupted."""


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated"),
                                             (signal.SIGINT, 130, "interrupted")])
@pytest.mark.parametrize("fresh", [True, False])
def test_a_signal_during_training_leaves_the_folder_as_it_was(tmp_path, capsys, sig, code,
                                                              word, fresh):
    out = tmp_path / "out"
    if not fresh:
        old_folder(out)

    def signal_once_claimed():
        deadline = time.monotonic() + 120
        while not holds(os.getpid(), out) and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)  # inside the training, which takes many seconds
        os.kill(os.getpid(), sig)

    sender = threading.Thread(target=signal_once_claimed)
    sender.start()
    try:
        assert main([*LONG_TRAIN, "--out", str(out)]) == code
    finally:
        sender.join()
    assert capsys.readouterr().err == f"cartpos: {word}\n"
    if fresh:
        assert not out.exists()  # created by the run, removed on the way out
    else:
        assert visible(out) == {**OLD, **USER}
        assert_clean(out)


@pytest.mark.slow
def test_sigterm_to_a_cartpos_process(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cartpos.cli.main", *LONG_TRAIN, "--out",
                             str(out)], stderr=subprocess.PIPE, text=True, env=_env())
    deadline = time.monotonic() + 120
    while not holds(proc.pid, out):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 143 and err == "cartpos: terminated\n"
    assert not out.exists()


@pytest.mark.slow
def test_reproduce_keeps_the_users_files_in_figures_and_beyond(tmp_path, capsys):
    out = tmp_path / "results"
    commit(out, {"report.md": "old report", "figures/old.png": "old figure",
                 "beyond/maps/old.png": "old map"})
    write_set(out, {"figures/mine.png": "my figure", "beyond/mine.txt": "my notes"})
    assert main(["reproduce", "--out", str(out), "--seeds", "1", "--integrator", "paper-code",
                 "--samples", "4", "--no-progress", "--no-baselines", "--no-beyond"]) == 0
    capsys.readouterr()
    seen = visible(out)
    assert seen["figures/mine.png"] == "my figure" and seen["beyond/mine.txt"] == "my notes"
    assert "figures/old.png" not in seen and "beyond/maps/old.png" not in seen
    assert seen["report.md"].startswith("#") and len(seen) > 40
    assert_clean(out)


def test_columns_csv_text_is_the_frames_csv_text():
    import pandas as pd

    from cartpos.infra.io import columns_csv_text, csv_text

    rng = np.random.default_rng(7)
    for n in (0, 1, 37):
        f = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
        f[rng.random(n) < 0.2] = np.nan
        f[rng.random(n) < 0.1] = np.inf
        f[rng.random(n) < 0.1] = -0.0
        cols = {"seed": rng.integers(-2**62, 2**62, n, dtype=np.int64),
                "step": np.arange(n, dtype=np.int32), "x": f, "y": np.round(f, 2)}
        for header in (True, False):
            assert columns_csv_text(cols, header) == csv_text(pd.DataFrame(cols), header)
    assert columns_csv_text({"a": np.array([0.1, np.nan])}) == "a\n0.10000000000000001\n\n"
    cols = {"u": np.array([2**64 - 1, 0], np.uint64), "x": np.array([-np.inf, np.nan]),
            "y": np.array([np.nan, 5e-324])}
    assert columns_csv_text(cols) == ("u,x,y\n18446744073709551615,-inf,\n"
                                      "0,,4.9406564584124654e-324\n")
    assert columns_csv_text(cols) == csv_text(pd.DataFrame(cols))
    with pytest.raises(TypeError, match="integer or float columns, got <U1"):
        columns_csv_text({"a": np.array(["x"])})
    with pytest.raises(ValueError, match=r"equal-length columns, got lengths \[1, 2\]"):
        columns_csv_text({"a": np.zeros(2), "b": np.zeros(1)})
