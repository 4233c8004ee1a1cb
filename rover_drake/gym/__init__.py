"""The station as gymnasium environments (needs the `gym` extra: `pip install rover-drake[gym]`).

    import gymnasium, rover_drake.gym  # registers the ids below
    env = gymnasium.make("RoverDrake/PushButton-v0", condition="seen")
    obs, info = env.reset(seed=0)  # the scene of task.sample_scene(0, "seen"); info["instruction"] says what to do

`make_env(task, condition, ...)` builds the same env directly; see `rover_drake/gym/env.py`.
"""

from __future__ import annotations

import gymnasium

from rover_drake.gym.env import GYM_OBS_KEYS, RoverGymEnv, build_env_diagram, make_env, policy_observation

# gymnasium id -> task name
ENV_IDS = {
    "RoverDrake/PickPlace-v0": "pick_place",
    "RoverDrake/PushButton-v0": "push_button",
    "RoverDrake/StackBowls-v0": "stack_bowls",
}


def register_envs() -> None:
    """Registers ENV_IDS with gymnasium (once; importing this package does it). No `max_episode_steps`: the env
    truncates at the task's time limit itself (`time_limit=` seconds overrides it)."""
    for env_id, task in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="rover_drake.gym.env:make_env", kwargs={"task": task})


register_envs()

__all__ = ["ENV_IDS", "GYM_OBS_KEYS", "RoverGymEnv", "build_env_diagram", "make_env", "policy_observation",
           "register_envs"]
