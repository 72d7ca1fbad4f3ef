"""Gymnasium's env-steps/s under uniformly random actions, one thread, for `cargo xtask bench`.

usage: gym_env_speed.py STEPS SEED ENV_ID [ENV_ID ...]
Prints one JSON object per env: {"env", "steps", "episodes", "seconds", "steps_per_s"}.
The env is `gym.make(id)` as users get it (TimeLimit and the default wrappers), reset when an
episode ends; actions are drawn beforehand with NumPy (so the time is the env's), and the
timing excludes building the env, as `sa env-speed` does.
"""
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

steps, seed = int(sys.argv[1]), int(sys.argv[2])
for env_id in sys.argv[3:]:
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, size=(steps, low.shape[0]))
    env.reset(seed=seed)
    episodes = 0
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episodes += 1
            env.reset()
    seconds = time.perf_counter() - start
    print(json.dumps({"env": env_id, "steps": steps, "episodes": episodes,
                      "seconds": seconds, "steps_per_s": steps / seconds}), flush=True)
    env.close()
