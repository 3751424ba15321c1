"""Hostile user code and Ray addresses: refused as the function's own error, never mixed.

User rewards are small modules written into a temporary folder on ``sys.path`` (one module
name per case, so no import cache is shared). Every refusal is one line naming the reward
(and, for a bad call, the transition), exit code 2, and the study file and store as they were.
"""

from __future__ import annotations

import importlib
import json
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.study.runner import run_study
from cartpos.study.spec import study_from_dict
from cartpos.study.store import decode, open_reader
from hostile import refused

STUDY = """\
name = "users"
seeds = "0:2"
[base]
samples = 2
rounds = 2
steps = 4
[[arm]]
name = "mine"
reward = "{reward}"
"""

CALLS = {
    "bool": ("return x_next > r", r"returned the bool (True|False), not a number"),
    "numpy-bool": ("import numpy\n    return numpy.bool_(True)", r"returned the bool True"),
    "huge-int": ("return 10**400", r"returned an integer of 401 digits, too large for a float"),
    "none": ("return None", r"returned None, not a number"),
    "string": ("return '1.0'", r"returned str '1.0', not a number"),
    "complex": ("return 1j", r"returned complex 1j, not a number"),
    "list": ("return [1.0]", r"returned list \[1.0\], not a number"),
    "keyboard-interrupt": ("raise KeyboardInterrupt('mine')",
                           r"raised KeyboardInterrupt: mine \(.*\) \(raised by the function, not "
                           r"Ctrl-C\) at x="),
    "system-exit": ("raise SystemExit(3)", r"raised SystemExit: 3 .* at x="),
    "value-error": ("raise ValueError('boom')", r"raised ValueError: boom .* at x="),
    "recursion": ("return reward(x_next, r)", r"raised RecursionError"),
    "zero-division": ("return 1 / 0", r"raised ZeroDivisionError"),
}
"""Rewards whose call goes wrong: (body of ``reward(x_next, r)``, message)."""

LOADS = {
    "import-interrupt": ("raise KeyboardInterrupt('at import')\n",
                         r"importing module '.*' failed: KeyboardInterrupt: at import"),
    "import-exit": ("raise SystemExit(4)\n", r"importing module '.*' failed: SystemExit: 4"),
    "import-error": ("1 / 0\n", r"importing module '.*' failed: ZeroDivisionError"),
    "no-function": ("x = 1\n", r"has no function 'reward'"),
    "not-callable": ("reward = 3.0\n", r"has no function 'reward'"),
    "three-args": ("def reward(a, b, c):\n    return 0.0\n", r"has the signature \(a, b, c\)"),
    "keyword-only": ("def reward(x_next, r, *, k):\n    return 0.0\n",
                     r"required keyword-only parameters"),
}
"""Modules that cannot give a reward at all: (module source, message)."""


def _module(folder: Path, case: str, source: str) -> str:
    name = "hostile_" + case.replace("-", "_")
    (folder / f"{name}.py").write_text(source)
    sys.modules.pop(name, None)
    importlib.invalidate_caches()
    return name


def _study(folder: Path, reward: str) -> Path:
    f = folder / "users.toml"
    f.write_text(STUDY.format(reward=reward))
    return f


@pytest.mark.parametrize("command", ["study-run", "train"])
@pytest.mark.parametrize("case", CALLS)
def test_a_reward_call_that_goes_wrong(case, command, capsys, folder):
    body, match = CALLS[case]
    name = _module(folder, case, f"def reward(x_next, r):\n    {body}\n")
    if command == "train":
        argv = ["train", "--reward", f"{name}:reward", "--samples", "2", "--rounds", "2",
                "--steps", "4", "--json", "--engine", "reference", "--no-progress"]
        keep = []
    else:
        f = _study(folder, f"{name}:reward")
        argv = ["study", "run", str(f), "--no-progress", "--engine", "reference"]
        keep = [f]
    err = refused(argv, rf"reward '{name}:reward' {match}", capsys, folder, keep=keep)
    assert "interrupted" not in err


@pytest.mark.parametrize("command", ["run", "status", "report", "export", "train"])
@pytest.mark.parametrize("case", LOADS)
def test_a_module_that_gives_no_reward(case, command, capsys, folder):
    source, match = LOADS[case]
    name = _module(folder, case, source)
    if command == "train":
        argv = ["train", "--reward", f"{name}:reward", "--json", "--engine", "reference"]
        keep = []
    else:
        f = _study(folder, f"{name}:reward")
        argv = ["study", command, str(f), *(["--format", "csv"] if command == "export" else []),
                *(["--no-progress"] if command == "run" else [])]
        keep = [f]
    refused(argv, rf"reward '{name}:reward'.*{match}", capsys, folder, keep=keep)


def test_user_prints_go_to_stderr_and_json_stays_clean(capsys, folder):
    name = _module(folder, "printer", "print('hello from import')\n"
                                      "def reward(x_next, r):\n"
                                      "    print('hello from the call')\n"
                                      "    return -abs(x_next - r)\n")
    f = _study(folder, f"{name}:reward")
    assert main(["study", "status", str(f), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["total"] == 2 and "hello from import" in err
    assert main(["train", "--reward", f"{name}:reward", "--samples", "2", "--rounds", "2",
                 "--steps", "4", "--json", "--engine", "reference", "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) and "hello" not in out and "hello from the call" in err


def test_a_random_reward_is_named_as_irreproducible(capsys, folder):
    name = _module(folder, "dice", "import random\n"
                                   "def reward(x_next, r):\n"
                                   "    return random.random()\n")
    assert main(["train", "--reward", f"{name}:reward", "--samples", "2", "--rounds", "2",
                 "--steps", "4", "--json", "--engine", "reference", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"warning: reward '{name}:reward' gave" in err and "cannot be reproduced" in err
    assert err.count("warning") == 1


# ---------------------------------------------------------------------- edited functions
def _rows(store: Path) -> dict[str, list[tuple[int, np.ndarray]]]:
    r = open_reader(store)
    try:
        out: dict[str, list] = {}
        for cid in r.counts():
            out[cid] = [(s, g) for s, g in r.read(cid, ("greedy_rewards",))]
        return out
    finally:
        r.close()


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_an_edited_function_never_joins_the_rows_of_the_old(capsys, folder):
    """Edit a user function between two runs of one study: no config holds rows of both."""
    mod = folder / "edited_reward.py"

    def version(value: str) -> None:
        mod.write_text(f"def reward(x_next, r):\n    return {value}\n")
        sys.modules.pop("edited_reward", None)
        importlib.invalidate_caches()

    def study(seeds: str):
        return study_from_dict({"name": "edited", "seeds": seeds,
                                "base": {"samples": 2, "rounds": 2, "steps": 4},
                                "arm": [{"name": "mine", "reward": "edited_reward:reward"}]},
                               "edited.toml")

    store = folder / "edited.sqlite"
    version("-1.0")
    first = study("0:3")
    run_study(first, store, progress=False, engine="reference")
    version("-2.5")  # the edit: another value, another length of source
    second = study("0:6")
    assert second.cells[0].config_id != first.cells[0].config_id
    assert second.cells[0].config.record_id() == first.cells[0].config.record_id()
    res = run_study(second, store, progress=False, engine="reference")
    err = capsys.readouterr().err
    assert res.new == 6, "every seed of the new version is trained, none is taken from the old"
    assert "changed since its 3 stored runs (the source of module 'edited_reward' changed, " \
           "the function's code changed)" in err
    rows = _rows(store)
    assert sorted(len(v) for v in rows.values()) == [3, 6]
    for cid, runs in rows.items():
        values = {float(v) for _, g in runs for v in g}
        assert len(values) == 1, f"config {cid} mixes versions {values}"
    new = rows[second.cells[0].config_id]
    assert {float(v) for _, g in new for v in g} == {-2.5}
    # a plain resume of the old file after the edit trains again too, never reuses old rows
    again = run_study(first, store, progress=False, engine="reference")
    assert again.new == 0  # seeds 0:3 of the new version are already there
    r = open_reader(store)
    try:
        codes = r.code_records()
        assert set(codes) == set(rows) and len({c["code_id"] for c in codes.values()}) == 2
    finally:
        r.close()
    assert decode("greedy_rewards", b"").size == 0


def test_another_module_of_the_same_name_is_another_identity(folder, tmp_path_factory,
                                                             monkeypatch):
    other = tmp_path_factory.mktemp("other")
    (folder / "twin_reward.py").write_text("def reward(x_next, r):\n    return -1.0\n")
    (other / "twin_reward.py").write_text("def reward(x_next, r):\n    return -1.0  # copy\n")
    spec = {"name": "twin", "seeds": "0:2", "arm": [{"name": "a", "reward": "twin_reward:reward"}]}
    sys.modules.pop("twin_reward", None)
    a = study_from_dict(spec).cells[0].config_id
    monkeypatch.syspath_prepend(str(other))
    sys.modules.pop("twin_reward", None)
    importlib.invalidate_caches()
    b = study_from_dict(spec).cells[0].config_id
    sys.modules.pop("twin_reward", None)
    assert a != b


def test_builtin_and_expression_keys_are_the_record_id(folder):
    study = study_from_dict({"name": "keys", "seeds": "0:2", "arm": [
        {"name": "R1", "reward": "quadratic"}, {"name": "e", "reward_expr": "-abs(x_next - r)"}]})
    for c in study.cells:
        assert c.config_id == c.config.record_id() and c.reward_identity is None


# ---------------------------------------------------------------------- Ray addresses
class Listener:
    """A TCP listener on 127.0.0.1 that is not Ray: silent, or answering HTTP/1."""

    def __init__(self, reply: bytes | None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.reply = reply
        self.conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            if self.reply is not None:
                try:
                    c.recv(64)
                    c.sendall(self.reply)
                    c.close()
                except OSError:
                    pass

    def close(self) -> None:
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.fixture(params=["silent", "http", "closes"])
def not_ray(request):
    reply = {"silent": None, "http": b"HTTP/1.1 400 Bad Request\r\n\r\n", "closes": b""}
    lst = Listener(reply[request.param])
    yield request.param, lst
    lst.close()


def test_a_listener_that_is_not_ray_is_refused_in_bounded_time(not_ray, capsys, folder,
                                                               monkeypatch):
    import cartpos.study.ray_backend as rb

    _kind, lst = not_ray
    monkeypatch.setattr(rb, "CONNECT_TIMEOUT_S", 1.5)
    monkeypatch.setattr(rb.check_reachable, "__defaults__", (1.5,))
    f = _study(folder, "quadratic")
    t0 = time.monotonic()
    refused(["study", "run", str(f), "--backend", "ray", "--ray-address",
             f"127.0.0.1:{lst.port}", "--no-progress"],
            rf"something listens at '127.0.0.1:{lst.port}', but it is not a Ray head", capsys,
            folder, keep=[f])
    assert time.monotonic() - t0 < 10


@pytest.mark.parametrize("address", ["nohost", "127.0.0.1:99999", "127.0.0.1:port", ":80",
                                     "127.0.0.1:", "ray://", "http://127.0.0.1:80"])
def test_a_malformed_ray_address_is_refused_without_connecting(address, capsys, folder,
                                                               monkeypatch):
    def no_connect(*a, **k):
        raise AssertionError("connected")

    monkeypatch.setattr(socket, "create_connection", no_connect)
    f = _study(folder, "quadratic")
    refused(["study", "run", str(f), "--backend", "ray", "--ray-address", address,
             "--no-progress"], "--ray-address must be host:port, ray://host:port or auto",
            capsys, folder, keep=[f])


def test_a_closed_port_is_refused_at_once(capsys, folder):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    f = _study(folder, "quadratic")
    refused(["study", "run", str(f), "--backend", "ray", "--ray-address", f"127.0.0.1:{port}",
             "--no-progress"], rf"cannot reach the Ray cluster at '127.0.0.1:{port}'", capsys,
            folder, keep=[f])


def test_the_probe_of_a_silent_listener_is_interruptible():
    from cartpos.study.ray_backend import check_reachable

    lst = Listener(None)

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 0.5)
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            check_reachable(f"127.0.0.1:{lst.port}", timeout=60.0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        lst.close()
    assert time.monotonic() - t0 < 5


def test_a_worker_whose_module_differs_refuses_the_chunk(folder):
    """A chunk carries the code ids the driver keyed; another module on a worker is refused."""
    from cartpos.errors import RewardError
    from cartpos.study.runner import execute_chunk, plan_chunks

    name = _module(folder, "planned", "def reward(x_next, r):\n    return -abs(x_next - r)\n")
    study = study_from_dict({"name": "w", "seeds": "0:1",
                             "base": {"samples": 1, "rounds": 1, "steps": 2},
                             "arm": [{"name": "a", "reward": f"{name}:reward"}]})
    chunk = next(plan_chunks(study, None, engine="reference"))
    assert chunk.codes == ((f"{name}:reward", study.cells[0].reward_identity["code_id"]),)
    _module(folder, "planned", "def reward(x_next, r):\n    return -2.0 * abs(x_next - r)\n")
    with pytest.raises(RewardError, match=rf"reward '{name}:reward' here .* is not the code the "
                                          "study was planned with"):
        execute_chunk(chunk)


def test_a_printing_reward_is_not_compiled(folder):
    """numba's print writes to the C stdout; a printing reward trains in the reference loop."""
    from cartpos.learn.engine.user_cfunc import compiled_reward

    name = _module(folder, "prints", "def helper(x):\n    print(x)\n    return x\n"
                                     "def reward(x_next, r):\n"
                                     "    return -abs(helper(x_next) - r)\n")
    cf, reason = compiled_reward(f"{name}:reward")
    assert cf is None and "it calls print" in reason


def test_a_real_interrupt_inside_a_reward_is_still_an_interrupt():
    """Ctrl-C while the function runs is the user's (exit 130), not the function's error."""
    from cartpos.rewards.user import checked_scorer

    def slow(x_next, r):
        t = time.monotonic()
        while time.monotonic() - t < 5:
            pass
        return 0.0

    score = checked_scorer(slow, 2, "slow")
    previous = signal.signal(signal.SIGALRM, signal.default_int_handler)
    signal.setitimer(signal.ITIMER_REAL, 0.3)
    try:
        with pytest.raises(KeyboardInterrupt):
            score(0.0, 0.0, 1.0, 0.0, 0.0, 10.0, 0.2)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
