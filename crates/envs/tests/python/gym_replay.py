"""Replay actions in Gymnasium's own MuJoCo env from a given state; print the trajectory as JSON.

stdin: {"env": "HalfCheetah-v5", "qpos": [...], "qvel": [...], "actions": [[...], ...],
        "wrapped": false}
"wrapped": true steps `gym.make`'s full wrapper stack (TimeLimit included), else the raw env.
stdout: {"obs0": [...], "steps": [{"obs", "reward", "terminated", "truncated", "info"}, ...]}
"""
import json
import sys
import warnings

warnings.filterwarnings("ignore")
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

req = json.load(sys.stdin)
env = gym.make(req["env"])
if not req.get("wrapped", False):
    env = env.unwrapped
env.reset(seed=0)
env.unwrapped.set_state(np.array(req["qpos"]), np.array(req["qvel"]))
out = {"obs0": env.unwrapped._get_obs().tolist(), "steps": []}
for a in req["actions"]:
    obs, reward, terminated, truncated, info = env.step(np.array(a))
    out["steps"].append(
        {
            "obs": np.asarray(obs).tolist(),
            "reward": float(reward),
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "info": {k: float(v) for k, v in info.items() if np.ndim(v) == 0},
        }
    )
json.dump(out, sys.stdout)
