"""The tasks in the real station: experts succeed, success starts false, determinism, failures are not errors."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from rover_drake.rollout import run_episode, run_expert_episode
from rover_drake.station import validate_action
from rover_drake.systems.loop import build_loop
from rover_drake.tasks import get_task, task_conditions

# Two seeds per task-condition keep this file short; `python -m rover_drake.rollout.measure_experts` measures 50.
CASES = [(n, c, s) for n, c in task_conditions() for s in (1, 2)]


class HoldPolicy:
    """Zero pose deltas, gripper open: the arm holds still. Records the times it was asked at."""

    frame, chunk_length = "world", 1

    def __init__(self):
        self.times = []

    def predict_action(self, obs, n, rng):
        self.times.append(obs["time"])
        return np.tile([0, 0, 0, 0, 0, 0, -1.0], (n, 1))


def held_station(task, scene):
    """A base-only loop whose policy holds still, its simulator and plant context (for poking the plant)."""
    loop = build_loop(task, scene, policy=HoldPolicy(), rover=False, cameras=False)
    sim = Simulator(loop.diagram)
    loop.reset(sim.get_mutable_context())
    sim.Initialize()
    return loop, sim, loop.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())


@pytest.mark.parametrize("name,condition,seed", CASES)
def test_expert_succeeds(name, condition, seed):
    result = run_expert_episode(name, condition, seed, render=False)
    assert result.success and not result.failed, (result.steps, result.scene.instruction)
    assert result.steps < get_task(name).time_limit / 0.1


@pytest.mark.parametrize("name", ["pick_place", "push_button", "stack_bowls"])
def test_success_is_false_at_the_start(name):
    task = get_task(name)
    scene = task.sample_scene(0, "seen")
    loop, sim, pc = held_station(task, scene)
    assert not task.success(loop.plant, pc, scene) and not task.failed(loop.plant, pc, scene)
    sim.AdvanceTo(0.1)  # and holding still for a tick changes nothing
    assert not task.success(loop.plant, pc, scene) and not task.failed(loop.plant, pc, scene)


def test_same_seed_same_trajectory():
    a = run_expert_episode("pick_place", "seen", 4, max_steps=6, record=True)
    b = run_expert_episode("pick_place", "seen", 4, max_steps=6, record=True)
    assert a.steps == b.steps == 6
    for key in ("state", "action", "time", "overhead", "wrist"):
        np.testing.assert_array_equal(a.record[key], b.record[key])
    assert a.record["overhead"].shape == (6, 128, 128, 3) and a.record["overhead"].dtype == np.uint8
    np.testing.assert_allclose(a.record["time"], np.arange(6) * 0.1, atol=1e-9)
    assert not np.array_equal(a.record["state"][0], a.record["state"][-1])  # the arm did move
    c = run_expert_episode("pick_place", "seen", 5, max_steps=6, record=True)
    assert not np.array_equal(a.record["state"][1:], c.record["state"][1:])


def test_observation_has_the_documented_form():
    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    loop = build_loop(task, scene, policy=HoldPolicy(), rover=False)
    obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context())
    assert obs["overhead"].shape == obs["wrist"].shape == (128, 128, 3)
    assert obs["state"].shape == (8,) and obs["state"].dtype == np.float32
    np.testing.assert_array_equal(obs["state"][6:], [1.0, 0.0])  # gripper starts open
    assert obs["instruction"] == scene.instruction and obs["time"] == 0.0
    assert "privileged" not in obs  # a learned policy sees no object poses


def test_experts_see_privileged_object_states():
    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    loop = build_loop(task, scene, rover=False)  # the default base policy is the scripted one
    priv = loop.diagram.GetOutputPort("observation").Eval(loop.create_context())["privileged"]
    assert set(priv["objects"]) == {"panel_0", "panel_1"}
    assert priv["joints"] == {"panel_0/button_joint": pytest.approx(0.0, abs=1e-6),
                              "panel_1/button_joint": pytest.approx(0.0, abs=1e-6)}
    assert priv["gripper_width"] == pytest.approx(0.09, abs=1e-3)
    assert priv["scene"] is scene


def test_an_object_off_the_table_is_a_failure_not_an_error():
    task = get_task("pick_place")
    scene = task.sample_scene(0, "seen")
    loop, sim, pc = held_station(task, scene)
    plant = loop.plant
    body = plant.GetBodyByName("body", plant.GetModelInstanceByName("block_1"))
    plant.SetFreeBodyPose(pc, body, RigidTransform([0.6, -0.7, 0.9]))  # beyond the edge
    sim.AdvanceTo(0.5)
    assert task.failed(plant, pc, scene) and not task.success(plant, pc, scene)
    assert plant.EvalBodyPoseInWorld(pc, body).translation()[2] < 0.7  # it fell


def test_pressing_the_wrong_button_fails():
    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    loop, sim, pc = held_station(task, scene)
    other = next(o.name for o in scene.objects if o.name != scene.target["object"])
    joint = loop.plant.GetJointByName("button_joint", loop.plant.GetModelInstanceByName(other))
    joint.set_translation(pc, -0.01)
    assert task.failed(loop.plant, pc, scene) and not task.success(loop.plant, pc, scene)


def test_bad_actions_raise():
    with pytest.raises(ValueError, match="non-finite"):
        validate_action([0, 0, np.nan, 0, 0, 0, 1])
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        validate_action(np.zeros(6))


def test_any_base_policy_drives_the_episode():
    task = get_task("push_button")
    policy = HoldPolicy()
    loop = build_loop(task, task.sample_scene(0, "seen"), policy=policy, rover=False, cameras=False)
    r = run_episode(loop, max_steps=3)
    assert r.steps == 3 and not r.success
    # asked once per tick (the station may pull the action once more at the time limit)
    assert policy.times[:3] == pytest.approx([0.0, 0.1, 0.2])


def test_button_is_spring_loaded():
    from pydrake.multibody.tree import ForceElementIndex, PrismaticSpring

    task = get_task("push_button")
    scene = task.sample_scene(0, "seen")
    loop, sim, pc = held_station(task, scene)
    plant = loop.plant
    springs = [plant.get_force_element(ForceElementIndex(i)) for i in range(plant.num_force_elements())]
    springs = [s for s in springs if isinstance(s, PrismaticSpring)]
    assert len(springs) == 2 and all(s.stiffness() > 0 for s in springs)  # made by Drake's SDFormat parser
    name = scene.target["object"]
    joint = plant.GetJointByName("button_joint", plant.GetModelInstanceByName(name))
    joint.set_translation(pc, -0.011)
    assert task.success(plant, pc, scene)
    sim.AdvanceTo(0.3)
    assert joint.get_translation(pc) > -0.002  # sprang back out
    assert not task.success(plant, pc, scene)


def test_rollout_checks_report_success_per_task():
    """The training logs' rollout check: episodes cycle over the (task, condition) pairs on validation seeds,
    and each task's rate is reported beside the overall one."""
    from rover_drake.rollout.checks import policy_success

    out = policy_success(HoldPolicy(), [("push_button", "seen"), ("stack_bowls", "seen"), ("push_button", "seen")],
                         episodes=3, max_steps=2)
    assert out["rollout_episodes"] == 3 and out["rollout_success"] == 0.0  # holding still wins nothing
    assert {k for k in out if k.startswith("rollout_success_")} == {"rollout_success_push_button",
                                                                     "rollout_success_stack_bowls"}
    assert out["rollout_success_push_button"] == out["rollout_success_stack_bowls"] == 0.0
    with pytest.raises(ValueError, match="task and condition"):
        policy_success(HoldPolicy(), [("", "")], episodes=1)
