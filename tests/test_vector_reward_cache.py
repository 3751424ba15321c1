"""The vector environment's compiled rewards are built at construction and cached per machine.

A second process that builds the same expression reward (and potential) loads the kernel
from numba's on-disk cache: no compile, and the first step costs a fraction of a CPU-second.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.learn.engine import envscore
from cartpos.rewards import reward_program
from cartpos.rewards.potential import potential_program

REWARD = "expr:-(x_next - r)**2 - 0.25*V**2 + 0.5"
POTENTIAL = "-abs(x - r) / 3"

PROBE = textwrap.dedent(f"""
    import json, sys, time
    import numpy as np
    from cartpos.learn.engine import envscore
    from cartpos.envs.vector_env import CartPositionVectorEnv
    t0 = time.process_time()
    envs = CartPositionVectorEnv(num_envs=8, reward={REWARD!r}, potential={POTENTIAL!r},
                                 observation="position-velocity")
    t1 = time.process_time()
    envs.reset(seed=0)
    envs.step(np.full(8, 7))
    t2 = time.process_time()
    (kernel,) = envscore._SOURCES.values()
    json.dump({{"build_cpu_s": t1 - t0, "first_step_cpu_s": t2 - t1,
               "hits": sum(kernel.stats.cache_hits.values()),
               "misses": sum(kernel.stats.cache_misses.values())}}, sys.stdout)
""")


def _probe() -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    return json.loads(out.stdout)


@pytest.mark.slow
def test_a_second_process_loads_the_expression_kernel_from_the_cache():
    _probe()  # compiles on a machine that never built this pair, else loads it as well
    second = _probe()
    assert second["misses"] == 0 and second["hits"] == 1, second
    assert second["first_step_cpu_s"] < 0.5, second


def test_the_kernel_is_built_at_construction_and_named_by_its_program():
    envscore._SOURCES.clear()
    envs = CartPositionVectorEnv(num_envs=3, reward=REWARD, potential=POTENTIAL)
    (kernel,) = envscore._SOURCES.values()
    assert kernel.signatures  # compiled (or loaded) before any step
    text = envscore.kernel_source(reward_program(REWARD), potential_program(POTENTIAL))
    assert kernel.py_func.__module__.startswith("cartpos_reward_kernel_")
    with open(kernel.py_func.__code__.co_filename, encoding="utf-8") as fh:
        assert fh.read() == text
    assert f"reward: {reward_program(REWARD).text!r}" in text  # the programs name it
    assert f"potential: {potential_program(POTENTIAL).text!r}" in text
    envs.reset(seed=0)
    _, rew, *_ = envs.step(np.array([10, 5, 0]))
    single = [CartPositionVectorEnv(num_envs=1, reward=REWARD, potential=POTENTIAL)
              for _ in range(3)]
    for i, (e, a) in enumerate(zip(single, (10, 5, 0), strict=True)):
        e.reset(seed=0)
        assert e.step(np.array([a]))[1].tobytes() == rew[i:i + 1].tobytes()
