"""dm_control's env-steps/s under uniformly random actions, one thread, for `cargo xtask bench`.

usage: dmc_env_speed.py STEPS SEED ID [ID ...]   (ids as ours: dmc/<domain>-<task>)
Prints one JSON object per task: {"env", "steps", "episodes", "seconds", "steps_per_s"}.
The task is `suite.load(domain, task, task_kwargs={'random': seed})` as users get it, reset when
an episode ends (its last step); actions are drawn beforehand with NumPy within the action spec
(so the time is the env's), and the timing excludes building the env, as `sa env-speed` does.
The DAC code's four custom tasks are registered by importing the parity harness's definitions
(`crates/envs/tests/python/dmc_replay.py`), the one Python copy of them in this repository.
"""
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "disable")
warnings.filterwarnings("ignore")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "crates", "envs", "tests", "python"))
import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402
import dmc_replay  # noqa: E402,F401  (registers the custom tasks)

steps, seed = int(sys.argv[1]), int(sys.argv[2])
for env_id in sys.argv[3:]:
    domain, task = env_id.removeprefix("dmc/").split("-", 1)
    env = suite.load(domain, task, task_kwargs={"random": seed})
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(spec.minimum, spec.maximum, size=(steps, spec.shape[0]))
    env.reset()
    episodes = 0
    start = time.perf_counter()
    for a in actions:
        if env.step(a).last():
            episodes += 1
            env.reset()
    seconds = time.perf_counter() - start
    print(json.dumps({"env": env_id, "steps": steps, "episodes": episodes,
                      "seconds": seconds, "steps_per_s": steps / seconds}), flush=True)
