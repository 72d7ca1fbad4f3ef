"""Replay actions in dm_control's own suite tasks; print the trajectories as JSON.

stdin: {"domain": "cartpole", "task": "balance",
        "runs": [{"seed": 0, "episodes": [{"actions": [[...], ...],
                                           "state": null or {"qpos": [...], "qvel": [...]}},
                                          ...]},
                 ...]}
Each run is one `suite.load(domain, task, task_kwargs={'random': seed})`. Each of its episodes
starts with `env.reset()` (the task's RandomState carries on from the previous episode); with a
"state", `(qpos, qvel)` is then set inside `physics.reset_context()`. Every observation is flattened
in the key order of the task's OrderedDict.
stdout: {"runs": [{"episodes": [{"obs0": [...], "steps": [{"obs", "reward", "last"}, ...]}]}]}

The four tasks of the DAC code base (cheetah `backward`, fish `downleft`, walker `squat` and
`backward`) are registered here as docs/dmc-spec.md §8 describes them: a subclass of the suite task
that overrides `get_reward` alone, built by a factory with the parent task's time limit and control
timestep.
"""
import json
import os
import sys
import warnings

os.environ["MUJOCO_GL"] = "disable"  # nothing is rendered
warnings.filterwarnings("ignore")
import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_control.suite import cheetah, fish, walker  # noqa: E402
from dm_control.utils import rewards  # noqa: E402

INF = float("inf")
SQUAT_HEIGHT = 0.6


class CheetahBackward(cheetah.Cheetah):
    """Cheetah `run`, rewarded for the speed backwards."""

    def get_reward(self, physics):
        return rewards.tolerance(
            -physics.speed(),
            bounds=(cheetah._RUN_SPEED, INF),
            margin=cheetah._RUN_SPEED,
            value_at_margin=0,
            sigmoid="linear",
        )


class FishDownleft(fish.Upright):
    """Fish `upright`, rewarded for the torso's z axis pointing down."""

    def get_reward(self, physics):
        return rewards.tolerance(-physics.upright(), bounds=(1, 1), margin=1)


def _walker_reward(task, physics, height, sign):
    standing = rewards.tolerance(
        physics.torso_height(), bounds=(height, INF), margin=height / 2
    )
    upright = (1 + physics.torso_upright()) / 2
    stand_reward = (3 * standing + upright) / 4
    if task._move_speed == 0:
        return stand_reward
    move_reward = rewards.tolerance(
        sign * physics.horizontal_velocity(),
        bounds=(task._move_speed, INF),
        margin=task._move_speed / 2,
        value_at_margin=0.5,
        sigmoid="linear",
    )
    return stand_reward * (5 * move_reward + 1) / 6


class WalkerSquat(walker.PlanarWalker):
    """Walker `stand` at half the height."""

    def get_reward(self, physics):
        return _walker_reward(self, physics, SQUAT_HEIGHT, 1)


class WalkerBackward(walker.PlanarWalker):
    """Walker `walk`, backwards."""

    def get_reward(self, physics):
        return _walker_reward(self, physics, walker._STAND_HEIGHT, -1)


@cheetah.SUITE.add("benchmarking")
def backward(time_limit=cheetah._DEFAULT_TIME_LIMIT, random=None, environment_kwargs=None):
    physics = cheetah.Physics.from_xml_string(*cheetah.get_model_and_assets())
    task = CheetahBackward(random=random)
    return control.Environment(
        physics, task, time_limit=time_limit, **(environment_kwargs or {})
    )


@fish.SUITE.add("benchmarking")
def downleft(time_limit=fish._DEFAULT_TIME_LIMIT, random=None, environment_kwargs=None):
    physics = fish.Physics.from_xml_string(*fish.get_model_and_assets())
    task = FishDownleft(random=random)
    return control.Environment(
        physics,
        task,
        control_timestep=fish._CONTROL_TIMESTEP,
        time_limit=time_limit,
        **(environment_kwargs or {}),
    )


def _walker_env(task, time_limit, environment_kwargs):
    physics = walker.Physics.from_xml_string(*walker.get_model_and_assets())
    return control.Environment(
        physics,
        task,
        time_limit=time_limit,
        control_timestep=walker._CONTROL_TIMESTEP,
        **(environment_kwargs or {}),
    )


@walker.SUITE.add("benchmarking")
def squat(time_limit=walker._DEFAULT_TIME_LIMIT, random=None, environment_kwargs=None):
    task = WalkerSquat(move_speed=0, random=random)
    return _walker_env(task, time_limit, environment_kwargs)


def _walker_backward(time_limit=walker._DEFAULT_TIME_LIMIT, random=None, environment_kwargs=None):
    task = WalkerBackward(move_speed=walker._WALK_SPEED, random=random)
    return _walker_env(task, time_limit, environment_kwargs)


# Registered under the name `backward` (the cheetah's factory above already has that name here).
_walker_backward.__name__ = "backward"
walker.SUITE.add("benchmarking")(_walker_backward)


def flat(observation):
    return np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in observation.values()])


def main():
    req = json.load(sys.stdin)
    out = {"runs": []}
    for run in req["runs"]:
        env = suite.load(req["domain"], req["task"], task_kwargs={"random": run["seed"]})
        episodes = []
        for ep in run["episodes"]:
            ts = env.reset()
            obs0 = flat(ts.observation)
            state = ep.get("state")
            if state is not None:
                with env.physics.reset_context():
                    env.physics.data.qpos[:] = state["qpos"]
                    env.physics.data.qvel[:] = state["qvel"]
                obs0 = flat(env.task.get_observation(env.physics))
            steps = []
            for a in ep["actions"]:
                ts = env.step(np.array(a, dtype=np.float64))
                steps.append(
                    {"obs": flat(ts.observation).tolist(), "reward": float(ts.reward),
                     "last": bool(ts.last())}
                )
            episodes.append({"obs0": obs0.tolist(), "steps": steps})
        out["runs"].append({"episodes": episodes})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
