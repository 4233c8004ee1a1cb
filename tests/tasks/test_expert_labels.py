"""The experts' rise-first rule and the direct labels (`rise_first=False`) that on-policy collection can record."""
import numpy as np
import pytest

from rover_drake.tasks import get_task
from rover_drake.tasks.base import TABLE_TOP_Z


def _obs(scene, tcp, closed=False, width=0.1):
    objects = {o.name: {"position": list(o.position), "rpy": [0.0, 0.0, o.yaw]} for o in scene.objects}
    state = np.r_[tcp, 0.0, 0.0, 0.0, 0.0 if closed else 1.0, 1.0 if closed else 0.0]
    return {"state": state, "privileged": {"objects": objects, "gripper_width": width, "table_z": TABLE_TOP_Z,
                                           "scene": scene}}


def _goal_xy(scene):
    return np.asarray(scene.object(scene.target["object"]).position[:2], dtype=float)


@pytest.mark.parametrize("task_name,closed", [("pick_place", False), ("push_button", True), ("stack_bowls", False)])
def test_low_and_far_the_expert_rises_in_place_and_the_direct_label_heads_for_the_goal(task_name, closed):
    task = get_task(task_name)
    scene = task.sample_scene(3, "seen")
    goal = _goal_xy(scene)
    away = goal + np.array([0.0, 0.15]) if goal[1] < -0.25 else goal - np.array([0.0, 0.15])  # 15 cm off
    obs = _obs(scene, np.r_[away, TABLE_TOP_Z + 0.03], closed=closed)
    own = task.expert_action(scene, obs)
    direct = task.expert_action(scene, obs, rise_first=False)
    assert np.allclose(own[:2], 0.0) and own[2] > 0.5  # pure rise: nothing says where to go
    assert direct[2] > 0.0
    toward = (goal - away) / np.linalg.norm(goal - away)
    assert direct[:2] @ toward / np.linalg.norm(direct[:2]) > 0.95
    assert own[6] == direct[6]  # the gripper command does not depend on the rule


@pytest.mark.parametrize("task_name,closed", [("pick_place", False), ("push_button", True)])
def test_high_or_near_both_rules_give_the_same_action(task_name, closed):
    task = get_task(task_name)
    scene = task.sample_scene(4, "seen")
    goal = _goal_xy(scene)
    for tcp in (np.r_[goal + 0.15, TABLE_TOP_Z + 0.25], np.r_[goal + 0.01, TABLE_TOP_Z + 0.05]):
        obs = _obs(scene, tcp, closed=closed)
        np.testing.assert_array_equal(task.expert_action(scene, obs), task.expert_action(scene, obs, rise_first=False))

