"""The tasks in the real station: experts succeed, success starts false, determinism, failures are not errors."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from rover_drake.tasks import get_task, task_conditions
from rover_drake.tasks.episode import EpisodeRunner, run_episode

# Two seeds per task-condition keep this file short; `python -m rover_drake.tasks.measure_experts` measures 50.
CASES = [(n, c, s) for n, c in task_conditions() for s in (1, 2)]


@pytest.mark.parametrize("name,condition,seed", CASES)
def test_expert_succeeds(name, condition, seed):
    result = run_episode(name, condition, seed, render=False)
    assert result.success and not result.failed, (result.num_steps, result.scene.instruction)
    assert result.num_steps < get_task(name).time_limit / 0.1


@pytest.mark.parametrize("name", ["pick_place", "push_button", "stack_bowls"])
def test_success_is_false_at_the_start(name):
    task = get_task(name)
    runner = EpisodeRunner(task, task.sample_scene(0, "seen"))
    assert not runner.success() and not runner.failed()
    runner.step(np.zeros(7))  # and holding still for a tick changes nothing
    assert not runner.success() and not runner.failed()


def test_same_seed_same_trajectory():
    a = run_episode("pick_place", "seen", 4, max_steps=6, record=True)
    b = run_episode("pick_place", "seen", 4, max_steps=6, record=True)
    assert a.num_steps == b.num_steps == 6
    for key in ("state", "action", "time", "overhead", "wrist"):
        np.testing.assert_array_equal(a.steps[key], b.steps[key])
    assert a.steps["overhead"].shape == (6, 128, 128, 3) and a.steps["overhead"].dtype == np.uint8
    np.testing.assert_allclose(a.steps["time"], np.arange(6) * 0.1, atol=1e-9)
    assert not np.array_equal(a.steps["state"][0], a.steps["state"][-1])  # the arm did move
    c = run_episode("pick_place", "seen", 5, max_steps=6, record=True)
    assert not np.array_equal(a.steps["state"][1:], c.steps["state"][1:])


def test_observation_has_the_documented_form():
    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    obs = EpisodeRunner(task, scene).observe()
    assert obs["overhead"].shape == obs["wrist"].shape == (128, 128, 3)
    assert obs["state"].shape == (8,) and obs["state"].dtype == np.float32
    np.testing.assert_array_equal(obs["state"][6:], [1.0, 0.0])  # gripper starts open
    assert obs["instruction"] == scene.instruction and obs["time"] == 0.0
    priv = obs["privileged"]
    assert set(priv["objects"]) == {"panel_0", "panel_1"}
    assert priv["joints"] == {"panel_0/button_joint": pytest.approx(0.0, abs=1e-6),
                              "panel_1/button_joint": pytest.approx(0.0, abs=1e-6)}
    assert priv["gripper_width"] == pytest.approx(0.09, abs=1e-3)


def test_an_object_off_the_table_is_a_failure_not_an_error():
    task = get_task("pick_place")
    scene = task.sample_scene(0, "seen")
    runner = EpisodeRunner(task, scene)
    plant = runner.plant
    body = plant.GetBodyByName("body", plant.GetModelInstanceByName("block_1"))
    plant.SetFreeBodyPose(runner.plant_context, body, RigidTransform([0.6, -0.7, 0.9]))  # beyond the edge
    for _ in range(5):
        runner.step(np.zeros(7))
    assert runner.failed() and not runner.success()
    assert plant.EvalBodyPoseInWorld(runner.plant_context, body).translation()[2] < 0.7  # it fell


def test_pressing_the_wrong_button_fails():
    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    runner = EpisodeRunner(task, scene)
    other = next(o.name for o in scene.objects if o.name != scene.target["object"])
    joint = runner.plant.GetJointByName("button_joint", runner.plant.GetModelInstanceByName(other))
    joint.set_translation(runner.plant_context, -0.01)
    assert runner.failed() and not runner.success()


def test_bad_actions_and_policies_raise():
    task = get_task("push_button")
    runner = EpisodeRunner(task, task.sample_scene(0, "seen"))
    with pytest.raises(ValueError, match="non-finite"):
        runner.step([0, 0, np.nan, 0, 0, 0, 1])
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        runner.step(np.zeros(6))
    with pytest.raises(ValueError, match="policy must be None"):
        run_episode("push_button", "seen", 0, policy=42, render=False)


def test_a_callable_policy_drives_the_episode():
    seen = []

    def hold(obs):
        seen.append(obs["time"])
        return np.zeros(7)

    r = run_episode("push_button", "seen", 0, policy=hold, render=False, max_steps=3)
    assert r.num_steps == 3 and not r.success and seen == pytest.approx([0.0, 0.1, 0.2])


def test_button_is_spring_loaded():
    from pydrake.multibody.tree import ForceElementIndex, PrismaticSpring

    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    runner = EpisodeRunner(task, scene)
    plant = runner.plant
    springs = [plant.get_force_element(ForceElementIndex(i)) for i in range(plant.num_force_elements())]
    springs = [s for s in springs if isinstance(s, PrismaticSpring)]
    assert len(springs) == 2 and all(s.stiffness() > 0 for s in springs)  # made by Drake's SDFormat parser
    name = scene.target["object"]
    joint = plant.GetJointByName("button_joint", plant.GetModelInstanceByName(name))
    joint.set_translation(runner.plant_context, -0.011)
    assert runner.success()
    for _ in range(3):
        runner.step(np.zeros(7))
    assert joint.get_translation(runner.plant_context) > -0.002  # sprang back out
    assert not runner.success()
