"""The Ray backend on a two-node Ray cluster on this machine (``ray.cluster_utils.Cluster``).

Both nodes listen on 127.0.0.1 and hold one CPU each; the module shares the cluster. Every
store is compared with the local backend's, to the bit.
"""

import importlib.util
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cartpos.study import ray_backend
from cartpos.study.ray_backend import RayBackend
from cartpos.study.runner import run_study
from cartpos.study.spec import study_from_dict
from cartpos.study.store import count_runs
from conftest import TINY_STUDY as TINY
from conftest import dump_store as _dump
from conftest import local_dump
from conftest import study_toml as _toml

os.environ.pop("RAY_ADDRESS", None)  # never join a cluster named by the environment
pytestmark = pytest.mark.slow  # a two-node Ray cluster takes seconds to start
NODE = {"num_cpus": 1, "node_ip_address": "127.0.0.1"}
SRC = Path(ray_backend.__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cluster():
    """A head and one worker node, one CPU each, with this process connected as driver."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip("needs the [ray] extra")
    ray = ray_backend.import_ray(local=True)  # sets the loopback switch before Ray loads
    from ray.cluster_utils import Cluster

    # health checks every 0.5 s, so a lost node is declared dead within about 2 s (not 15 s)
    c = Cluster(initialize_head=True, head_node_args={
        **NODE, "include_dashboard": False,
        "_system_config": {"health_check_period_ms": 500, "health_check_failure_threshold": 3}})
    c.add_node(**NODE)
    ray.init(address=c.address, logging_level="WARNING")
    yield c
    ray.shutdown()
    c.shutdown()


def test_two_nodes_on_loopback(cluster):
    import ray

    nodes = [n for n in ray.nodes() if n["Alive"]]
    assert len(nodes) == 2
    assert {n["NodeManagerAddress"] for n in nodes} == {"127.0.0.1"}


def test_store_matches_local_backend_on_two_nodes(cluster, tmp_path):
    backend = RayBackend()
    res = run_study(study_from_dict(TINY), tmp_path / "ray.sqlite", backend=backend,
                    chunk_size=2, progress=False)
    assert (res.new, res.chunks) == (24, 12)
    assert backend.nodes_used() == 2  # both nodes trained chunks
    assert len({node for node, _, _ in backend.warm_ups}) == 2  # each loaded the engine
    assert _dump(tmp_path / "ray.sqlite") == local_dump(tmp_path, TINY)


def test_cli_joins_the_cluster_by_address(cluster, tmp_path):
    f = tmp_path / "tiny.toml"
    d = {**TINY, "seeds": "0:3"}
    f.write_text(_toml(d))
    store = tmp_path / "cli.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC),
                                                        os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "cartpos.cli.main", "study", "run", str(f), "--backend", "ray",
         "--ray-address", cluster.address, "--store", str(store), "--chunk-size", "2",
         "--no-progress"], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "12 new in 6 chunks on 2 Ray node(s)" in proc.stdout
    assert _dump(store) == local_dump(tmp_path, d)


def test_lost_node_costs_only_its_chunks(cluster, tmp_path):
    """Remove the worker node while it trains; its chunks run again on the head."""
    d = {**TINY, "name": "lost", "seeds": "0:120", "chunk_size": 30, "base": {"samples": 100},
         "grid": {"integrator": ["paper-code"]}}
    store = tmp_path / "lost.sqlite"
    (node,) = cluster.worker_nodes
    removed = []

    def remove() -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and count_runs(store) < 1:
            time.sleep(0.002)
        cluster.remove_node(node, allow_graceful=False)
        removed.append(node)

    thread = threading.Thread(target=remove, daemon=True)
    backend = RayBackend()
    thread.start()
    try:
        res = run_study(study_from_dict(d), store, backend=backend, progress=False)
    finally:
        thread.join()
        cluster.add_node(**NODE)  # the module's cluster has two nodes again
    assert removed and res.new == 240
    assert len(backend.resubmitted) >= 1  # what ran on the lost node ran again
    assert _dump(store) == local_dump(tmp_path, d)
