"""rover_drake.gym: the station as a gymnasium env (DrakeGymEnv over station + ObservationSystem)."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from rover_drake.gym import ENV_IDS, make_env, policy_observation  # noqa: E402
from rover_drake.interfaces import CAMERAS, OBS_STATE  # noqa: E402
from rover_drake.tasks import get_task  # noqa: E402

TASK = "push_button"
EASY_SEED = 0  # the noise-free push_button expert presses its button in 8 ticks


@pytest.fixture(scope="module")
def env():
    e = make_env(TASK, "seen", privileged=True, diagram_cache=3)
    yield e
    e.close()


def _equal(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a) and a.keys() == b.keys()


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_passes_and_render_returns_the_overhead_image(env_id):
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        # check_env only logs a warning (gymnasium.logger.warn) for, e.g., an observation outside its space
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # with the spec: also remakes the env for each declared render mode
    obs, _ = env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == obs["overhead"].shape
    np.testing.assert_array_equal(frame, obs["overhead"])
    env.close()


def test_spaces(env):
    space = env.observation_space
    assert set(space.spaces) == {*CAMERAS, OBS_STATE}
    for cam in CAMERAS:
        assert space[cam].dtype == np.uint8 and space[cam].shape[2] == 3
    assert space[OBS_STATE].dtype == np.float32 and space[OBS_STATE].shape == (8,)
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (7,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    assert env.time_step == pytest.approx(0.1)  # one step = one control tick


def test_reset_gives_the_seeds_scene_exactly(env):
    from rover_drake.systems.loop import build_loop

    first, _ = env.reset(seed=3)
    other, info = env.reset(seed=4)
    again, _ = env.reset(seed=3)
    assert _equal(first, again)
    assert not np.array_equal(first["overhead"], other["overhead"])
    assert info["seed"] == 4 and env.scene == get_task(TASK).sample_scene(3, "seen")
    # The same scene as the project's own loop sees it at tick 0 (built from task.sample_scene(3, "seen")).
    task = get_task(TASK)
    loop = build_loop(task, task.sample_scene(3, "seen"), rover=False)
    ref = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(3))
    np.testing.assert_array_equal(first[OBS_STATE], ref[OBS_STATE])
    for cam in CAMERAS:
        # Exactly: the robot's accent rings no longer share faces with their links (coplanar faces z-fought in
        # VTK, and two builds of one scene then differed in ~11-50 pixels).
        differ = np.any(first[cam] != ref[cam], axis=-1)
        assert not differ.any(), f"{cam}: {int(differ.sum())} pixels differ from the loop's tick-0 image"


def test_info_arrives_with_the_instruction(env):
    scene = get_task(TASK).sample_scene(5, "seen")
    _, info = env.reset(seed=5)  # DrakeGymEnv 1.51 ignores info_handler=; the env sets it afterwards
    assert info["instruction"] == scene.instruction and info["instruction"]
    assert (info["task"], info["condition"], info["seed"], info["step"]) == (TASK, "seen", 5, 0)
    assert info["success"] is False and info["failed"] is False
    _, _, _, _, info = env.step(np.zeros(7, dtype=np.float32))
    assert info["instruction"] == scene.instruction and info["step"] == 1
    assert info["time"] == pytest.approx(0.1)
    assert info["privileged"]["scene"] == scene  # privileged=True: for scripted policies only
    full = policy_observation(*env.reset(seed=5))
    assert full["instruction"] == scene.instruction and full["privileged"]["scene"] == scene


def test_scripted_expert_through_the_env_presses_the_button(env):
    task = get_task(TASK)
    obs, info = env.reset(seed=EASY_SEED)
    rewards = []
    for _ in range(40):
        action = task.expert_action(info["privileged"]["scene"], policy_observation(obs, info))
        obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        rewards.append(reward)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["success"] and rewards[-1] == 1.0 and sum(rewards[:-1]) == 0.0
    assert info["step"] <= 15


def test_actions_are_clipped_and_nan_never_reaches_the_robot(env):
    env.reset(seed=2)
    big = np.array([5.0, -3.0, 2.0, 0.0, 0.0, 9.0, 4.0], dtype=np.float32)
    clipped_obs = env.step(big)[0]
    env.reset(seed=2)
    unit_obs = env.step(np.clip(big, -1, 1))[0]
    assert _equal(clipped_obs, unit_obs)  # outside [-1, 1]: clipped, as in docs/interfaces.md

    before = env.simulator.get_context().get_time()
    for bad in ([np.nan] + [0.0] * 6, [0.0] * 5 + [np.inf, 0.0], [0.0] * 6):
        with pytest.raises(ValueError, match="gym action"):
            env.step(np.asarray(bad, dtype=np.float32))
    assert env.simulator.get_context().get_time() == before  # nothing was applied


def test_truncation_at_the_time_limit():
    env = make_env(TASK, time_limit=0.3)
    assert env.max_steps == 3
    env.reset(seed=EASY_SEED)
    hold = np.array([0, 0, 0, 0, 0, 0, -1], dtype=np.float32)
    flags = [env.step(hold)[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    env.close()


def test_bad_names_give_clear_errors():
    with pytest.raises(ValueError, match="unknown task 'nope'.*push_button"):
        make_env("nope")
    with pytest.raises(ValueError, match="push_button.*no condition 'unseen_object'"):
        make_env("push_button", "unseen_object")
    with pytest.raises(ValueError, match="unknown condition"):
        make_env("pick_place", "unseen_colour")
    with pytest.raises(ValueError, match="render_mode"):
        make_env("pick_place", render_mode="human")
    with pytest.raises(ValueError, match="seed"):
        make_env("pick_place").reset(seed=-1)
    with pytest.raises(ValueError, match="options"):
        make_env("pick_place").reset(seed=0, options={"scene": 1})


def test_registered_ids_take_the_condition():
    assert set(ENV_IDS) <= set(gymnasium.registry)
    assert {gymnasium.spec(i).kwargs["task"] for i in ENV_IDS} == {"pick_place", "push_button", "stack_bowls"}
    env = gymnasium.make("RoverDrake/PickPlace-v0", condition="unseen_object")
    _, info = env.reset(seed=7)
    assert (info["task"], info["condition"]) == ("pick_place", "unseen_object")
    assert info["instruction"] == get_task("pick_place").sample_scene(7, "unseen_object").instruction
    env.close()
