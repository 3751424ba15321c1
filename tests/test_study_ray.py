"""The Ray backend on one local Ray instance (2 CPUs, 127.0.0.1 only), shared by the module.

Every study here is also run by the local backend, and the two stores must hold the same rows,
to the bit. ``test_study_ray_cluster.py`` does the same on a two-node cluster.
"""

import importlib.util
import os
import signal
import socket
import sys
import threading
import time

import pytest

from cartpos.cli.main import main
from cartpos.errors import ConfigError
from cartpos.study import ray_backend
from cartpos.study.ray_backend import RayBackend, init_ray
from cartpos.study.runner import Chunk, run_study
from cartpos.study.spec import study_from_dict
from cartpos.study.store import count_runs
from conftest import TINY_STUDY as TINY
from conftest import dump_store as _dump
from conftest import local_dump
from conftest import study_toml as _toml

os.environ.pop("RAY_ADDRESS", None)  # never join a cluster named by the environment
pytestmark = pytest.mark.slow  # a Ray instance takes seconds to start

# 240 runs of the paper's protocol (100 samples) in 8 chunks of 30: each chunk trains long
# enough (a tenth of a second or more) for a worker to be killed in the middle of it.
KILL = {**TINY, "name": "kill", "seeds": "0:120", "chunk_size": 30, "base": {"samples": 100},
        "grid": {"integrator": ["paper-code"]}}


@pytest.fixture(scope="module")
def local_ray():
    """The module's Ray: a local instance of 2 CPUs started as ``--backend ray`` starts it."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip("needs the [ray] extra")
    ray = init_ray(None, num_cpus=2)  # imports Ray after setting its loopback switch
    yield ray
    ray.shutdown()


def test_without_ray_the_backend_exits_2_with_how_to_install(tmp_path, monkeypatch, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY, "seeds": "0:2"}))
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` does without Ray
    store = tmp_path / "s.sqlite"
    assert main(["study", "run", str(f), "--backend", "ray", "--store", str(store)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'cartpos[ray]'" in err
    assert not store.exists()


def test_ray_address_needs_the_ray_backend(tmp_path, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY, "seeds": "0:2"}))
    assert main(["study", "run", str(f), "--ray-address", "127.0.0.1:6379", "--store",
                 str(tmp_path / "s.sqlite")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'127.0.0.1:6379' needs --backend ray" in err


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the [ray] extra")
def test_unreachable_or_malformed_address_exits_2_before_any_store(tmp_path, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY, "seeds": "0:2"}))
    with socket.socket() as s:  # a loopback port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    store = tmp_path / "s.sqlite"
    for addr, msg in ((f"127.0.0.1:{port}", "cannot reach the Ray cluster at"),
                      ("headnode", "must be host:port, ray://host:port or auto, got 'headnode'")):
        assert main(["study", "run", str(f), "--backend", "ray", "--ray-address", addr,
                     "--store", str(store)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and msg in err
    assert not store.exists()


def test_loopback_addresses():
    assert ray_backend.on_loopback(None) and ray_backend.on_loopback("127.0.0.1:6379")
    assert ray_backend.on_loopback("ray://localhost:10001")
    assert ray_backend.on_loopback("[::1]:6379")
    # parsed only: nothing is contacted
    assert not ray_backend.on_loopback("head.example:6379")
    assert not ray_backend.on_loopback("auto")
    with pytest.raises(ray_backend.RayBackendError, match=r"got 'head\.example:99999'"):
        ray_backend.split_address("head.example:99999")


def test_bad_backend_options_are_refused():
    with pytest.raises(ray_backend.RayBackendError, match="max_attempts must be a positive"):
        RayBackend(max_attempts=0)


def test_local_instance_listens_on_loopback_only(local_ray):
    (node,) = local_ray.nodes()
    assert node["NodeManagerAddress"] == "127.0.0.1"
    assert local_ray.cluster_resources()["CPU"] == 2


def test_store_matches_local_backend_and_engine_loads_once_per_worker(local_ray, tmp_path):
    study = study_from_dict(TINY)
    # a separate pool of worker processes, so that every one starts without the engine
    backend = RayBackend(worker_env={"CARTPOS_TEST_POOL": "once"})
    res = run_study(study, tmp_path / "ray.sqlite", backend=backend, chunk_size=3,
                    progress=False)
    assert (res.new, res.chunks) == (24, 8)
    assert _dump(tmp_path / "ray.sqlite") == local_dump(tmp_path, TINY)
    loads = [pid for _, pid, _ in backend.warm_ups]
    trained = {pid for _, pid in backend.chunk_workers}
    assert len(loads) == len(set(loads))  # no worker process loads the engine twice
    assert trained <= set(loads)  # and every one that trained had loaded it
    assert sum(backend.chunk_workers.values()) == 8 > len(trained)  # workers are reused
    assert backend.nodes_used() == 1 and backend.resubmitted == []


def test_ensure_engine_loads_once_with_a_log_line(monkeypatch, capsys):
    monkeypatch.setattr(ray_backend, "_LOADED", set())
    seconds = ray_backend.ensure_engine()
    err = capsys.readouterr().err
    assert seconds > 0 and f"cartpos worker {os.getpid()}: loading the training engine" in err
    assert "engine ready in" in err
    assert ray_backend.ensure_engine() is None and capsys.readouterr().err == ""
    assert ray_backend.ensure_engine(programs=True) > 0  # expressions: their kernels, once
    assert "engine ready in" in capsys.readouterr().err
    assert ray_backend.ensure_engine(programs=True) is None
    assert ray_backend.ensure_engine() is None and capsys.readouterr().err == ""


def test_resume_from_a_local_store_and_chunk_order(local_ray, tmp_path):
    path = tmp_path / "mixed.sqlite"
    run_study(study_from_dict({**TINY, "seeds": "0:2"}), path, progress=False)  # 8 runs
    res = run_study(study_from_dict(TINY), path, backend=RayBackend(), chunk_size=1,
                    progress=False)
    assert res.new == 16 and res.chunks == 16
    assert _dump(path) == local_dump(tmp_path, TINY)


def test_cli_ray_backend_shows_nodes(local_ray, tmp_path, monkeypatch, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(_toml({**TINY, "seeds": "0:2"}))
    monkeypatch.chdir(tmp_path)
    assert main(["study", "run", str(f), "--backend", "ray", "--chunk-size", "2"]) == 0
    cap = capsys.readouterr()
    assert "8/8 runs" in cap.err and "nodes 1/1" in cap.err
    assert "on 1 Ray node(s)" in cap.out
    assert _dump(tmp_path / "results" / "tiny.sqlite") == local_dump(
        tmp_path, {**TINY, "seeds": "0:2"})


def test_error_in_a_run_reaches_the_driver_as_its_one_line(local_ray):
    bad = Chunk(0, ({"reward": "quadratic", "lr": 7.0},), ("x",), (), "compiled")
    with pytest.raises(ConfigError, match="lr"):
        list(RayBackend().run([bad]))


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        return int(fh.read().rsplit(")", 1)[1].split()[1])


def _our_workers(title: str) -> list[int]:
    """Ray worker processes of this test's instance (grandchildren of this process) now
    running ``title`` (Ray sets a worker's title to ``ray::<task>``)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        pid = int(entry)
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                name = fh.read().split(b"\0")[0].decode(errors="replace")
            if name == title and _parent(_parent(pid)) == os.getpid():
                found.append(pid)
        except (OSError, ValueError, IndexError):
            continue
    return found


def kill_a_worker_mid_chunk(killed: list, ready, stop: threading.Event | None = None,
                            timeout_s: float = 600) -> threading.Thread:
    """Once ``ready()`` holds, SIGKILL one of our workers while it trains a chunk, in a thread
    (``benchmarks/bench_ray.py`` uses it too); the pid killed goes to ``killed``."""
    stop = stop or threading.Event()

    def killer() -> None:
        t0 = time.monotonic()
        while not stop.is_set() and time.monotonic() - t0 < timeout_s:
            if ready():
                pids = _our_workers("ray::train_chunk")
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                    return
            time.sleep(0.002)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    return thread


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds workers in /proc")
def test_killed_worker_costs_only_its_chunk(local_ray, tmp_path):
    store = tmp_path / "kill.sqlite"
    killed: list[int] = []
    backend = RayBackend()
    thread = kill_a_worker_mid_chunk(killed, lambda: count_runs(store) >= 1)  # mid-study
    res = run_study(study_from_dict(KILL), store, backend=backend, progress=False)
    thread.join()
    assert len(killed) == 1
    assert len(backend.resubmitted) == 1  # only the killed worker's chunk ran again
    assert res.new == 240 and res.chunks == 8
    assert _dump(store) == local_dump(tmp_path, KILL)  # complete, no duplicate, same bits


def test_train_seeds_on_ray_writes_the_local_files(local_ray, tmp_path, capsys):
    """``train --seeds --backend ray`` goes through the same runner: the same files, to the bit."""
    tiny = ["--samples", "4", "--rounds", "3", "--steps", "15", "--n-train", "120",
            "--no-progress", "--seeds", "0:6", "--chunk-size", "2"]
    assert main(["train", *tiny, "--out", str(tmp_path / "local")]) == 0
    assert main(["train", *tiny, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    assert "6 trained now, 0 there before" in capsys.readouterr().out
    for name in ("runs.csv", "learning_curves.csv", "greedy.csv", "runs.json"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()
    assert _dump(tmp_path / "ray" / "runs.sqlite") == _dump(tmp_path / "local" / "runs.sqlite")


def test_ray_logs_are_plain_when_stderr_is_not_a_terminal(monkeypatch):
    import io

    from cartpos.study.ray_backend import plain_logs_unless_tty

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for name in ("RAY_COLOR_PREFIX", "RAY_DEDUP_LOGS"):
        monkeypatch.delenv(name, raising=False)
    plain_logs_unless_tty(Terminal())  # a terminal keeps Ray's colours
    assert "RAY_COLOR_PREFIX" not in os.environ and "RAY_DEDUP_LOGS" not in os.environ
    plain_logs_unless_tty(io.StringIO())  # a pipe or file: no escape codes
    assert (os.environ["RAY_COLOR_PREFIX"], os.environ["RAY_DEDUP_LOGS"]) == ("0", "0")
    monkeypatch.setenv("RAY_COLOR_PREFIX", "1")  # the environment's choice is kept
    plain_logs_unless_tty(io.StringIO())
    assert os.environ["RAY_COLOR_PREFIX"] == "1"


def test_a_worker_prints_to_stderr_so_json_stdout_stays_clean():
    # what a Ray task runs first: fd 1 moved onto fd 2, so a stray print is not on stdout
    import subprocess

    code = ("from cartpos.study.ray_backend import stdout_to_stderr as m\n"
            "import os\nm(); m()\nprint('from python'); os.write(1, b'from fd 1\\n')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.stdout == ""
    assert out.stderr.splitlines() == ["from python", "from fd 1"]
