"""Scene sampling, conditions, catalog and expert geometry: pure numpy, no station."""

import dataclasses
import math

import numpy as np
import pytest

from rover_drake.paths import models_dir
from rover_drake.tasks import get_task, task_conditions
from rover_drake.tasks import catalog
from rover_drake.tasks.expert_math import YAW_WINDOW, grasp_yaw, servo_action
from rover_drake.tasks.regions import SEEN_REGION, UNSEEN_POSITION_REGION, Rect, region, sample_separated

SEEDS = range(40)


def test_paper_task_conditions():
    assert set(task_conditions()) == {
        ("pick_place", "seen"), ("pick_place", "unseen_object"), ("pick_place", "unseen_position"),
        ("push_button", "seen"), ("push_button", "unseen_position"),
        ("stack_bowls", "seen"), ("stack_bowls", "unseen_position"),
    }


def test_unknown_names_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown task 'pick'.*pick_place, push_button, stack_bowls"):
        get_task("pick")
    with pytest.raises(ValueError, match="unknown condition 'unseen'.*seen, unseen_object, unseen_position"):
        get_task("pick_place").sample_scene(0, "unseen")
    with pytest.raises(ValueError, match="push_button.*no condition 'unseen_object'"):
        get_task("push_button").sample_scene(0, "unseen_object")
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        get_task("pick_place").sample_scene(-1, "seen")
    with pytest.raises(ValueError, match="unknown colour 'pink'"):
        catalog.block_url("cube", "pink")


@pytest.mark.parametrize("name,condition", task_conditions())
def test_same_seed_same_scene_and_seeds_differ(name, condition):
    task = get_task(name)
    a, b = task.sample_scene(7, condition), task.sample_scene(7, condition)
    assert a == b
    scenes = [task.sample_scene(s, condition) for s in range(10)]
    assert len({tuple(o.position for o in s.objects) for s in scenes}) == 10
    assert len({s.instruction for s in scenes}) > 1  # the instruction varies with the scene


@pytest.mark.parametrize("name,condition", task_conditions())
def test_positions_lie_in_their_condition_region(name, condition):
    task = get_task(name)
    for seed in SEEDS:
        for obj in task.sample_scene(seed, condition).objects:
            xy = obj.position[:2]
            if condition == "unseen_position":
                assert UNSEEN_POSITION_REGION.contains(xy) and not SEEN_REGION.contains(xy), (seed, obj)
            else:
                assert SEEN_REGION.contains(xy) and not UNSEEN_POSITION_REGION.contains(xy), (seed, obj)


def test_seen_and_unseen_regions_are_disjoint():
    assert not SEEN_REGION.overlaps(UNSEEN_POSITION_REGION)
    assert not SEEN_REGION.contains((0.59, -0.3), margin=0.0) and UNSEEN_POSITION_REGION.contains((0.59, -0.3))


@pytest.mark.parametrize("condition", ["seen", "unseen_object", "unseen_position"])
def test_pick_place_objects_per_condition(condition):
    task = get_task("pick_place")
    for seed in SEEDS:
        scene = task.sample_scene(seed, condition)
        blocks = [o for o in scene.objects if o.kind == "block"]
        assert len(blocks) == 2 and len({b.color for b in blocks}) == 2
        for b in blocks:
            if condition == "unseen_object":
                assert b.color in catalog.UNSEEN_COLORS and b.shape in catalog.UNSEEN_SHAPES
                assert b.color not in catalog.SEEN_COLORS and b.shape not in catalog.SEEN_SHAPES
            else:
                assert b.color in catalog.SEEN_COLORS and b.shape in catalog.SEEN_SHAPES
        block, square = scene.object(scene.target["object"]), scene.object(scene.target["place"])
        assert block.color in scene.instruction and catalog.SHAPE_WORDS[block.shape] in scene.instruction
        assert f"{square.color} square" in scene.instruction


def test_other_tasks_use_seen_colours_and_name_the_target():
    for name in ("push_button", "stack_bowls"):
        task = get_task(name)
        for cond in task.conditions:
            for seed in range(10):
                scene = task.sample_scene(seed, cond)
                assert all(o.color in catalog.SEEN_COLORS for o in scene.objects)
                assert scene.object(scene.target["object"]).color in scene.instruction


@pytest.mark.parametrize("condition", ["seen", "unseen_object", "unseen_position"])
def test_pick_place_counterfactual_names_the_other_block_and_keeps_the_square(condition):
    task = get_task("pick_place")
    for seed in SEEDS:
        scene = task.sample_scene(seed, condition)
        text, other_name = task.counterfactual(scene)
        named, other = scene.object(scene.target["object"]), scene.object(other_name)
        assert other.kind == "block" and other.name != named.name
        assert f"{other.color} {catalog.SHAPE_WORDS[other.shape]}" in text
        assert named.color not in text.replace(scene.object(scene.target["place"]).color + " square", "")
        # only the block's words change: the rest of the sentence, the square included, is the same
        assert text.replace(task.block_words(other), task.block_words(named), 1) == scene.instruction
    for name in ("push_button", "stack_bowls"):
        assert get_task(name).counterfactual(get_task(name).sample_scene(0)) is None


@pytest.mark.parametrize("name", ["pick_place", "stack_bowls", "push_button"])
def test_swapped_roles_name_the_rivals_and_only_them(name):
    task = get_task(name)
    for condition in task.conditions:
        for seed in SEEDS:
            scene = task.sample_scene(seed, condition)
            text, target = task.swapped_roles(scene)
            assert set(target) == set(scene.target) and text != scene.instruction
            for role, new in target.items():
                old, now = scene.object(scene.target[role]), scene.object(new)
                assert now.name != old.name and (now.kind == old.kind)
                assert f"{now.color} " in text
            # swapping back restores the scene's own words and target: only the naming words changed
            back = task.swapped_roles(dataclasses.replace(scene, instruction=text, target=target))
            assert back == (scene.instruction, scene.target)
            if name == "stack_bowls":  # the bowls trade roles
                assert target == {"object": scene.target["place"], "place": scene.target["object"]}
            if name == "pick_place":
                blocks = [o for o in scene.objects if o.kind == "block"]
                assert task.block_words(scene.object(target["object"])) in text
                assert f"{scene.object(target['place']).color} square" in text
                assert {target["object"], scene.target["object"]} == {b.name for b in blocks}


def test_objects_do_not_overlap():
    for name, cond in task_conditions():
        for seed in range(20):
            objs = get_task(name).sample_scene(seed, cond).objects
            for i in range(len(objs)):
                for j in range(i):
                    d = np.linalg.norm(np.subtract(objs[i].position[:2], objs[j].position[:2]))
                    assert d > 0.07, (name, cond, seed, objs[i].name, objs[j].name)


def test_scene_round_trips_through_a_dict():
    from rover_drake.tasks.base import Scene

    s = get_task("stack_bowls").sample_scene(3, "seen")
    assert Scene.from_dict(s.to_dict()) == s


def test_every_catalog_file_exists():
    root = models_dir() / "objects"
    prefix = catalog.PACKAGE + "/"
    urls = [catalog.block_url(s, c) for s in catalog.ALL_SHAPES for c in catalog.ALL_COLORS]
    urls += [catalog.bowl_url(z, c) for z in ("small", "large") for c in catalog.ALL_COLORS]
    urls += [catalog.panel_url(c) for c in catalog.ALL_COLORS] + [catalog.target_url(c) for c in catalog.ALL_COLORS]
    for url in urls:
        assert (root / url[len(prefix):]).is_file(), url


def test_region_sampling_keeps_discs_apart():
    rng = np.random.default_rng(0)
    reg = region(((0.0, 0.3), (0.0, 0.3)))
    for _ in range(50):
        pts = sample_separated(rng, [reg] * 3, [0.05] * 3)
        assert all(np.linalg.norm(pts[i] - pts[j]) >= 0.1 for i in range(3) for j in range(i))
        assert all(reg.contains(p) for p in pts)
    with pytest.raises(RuntimeError, match="too small"):
        sample_separated(rng, [reg] * 3, [0.2] * 3, max_tries=20)
    with pytest.raises(ValueError, match="lo < hi"):
        Rect((0.1, 0.0), (0.0, 1.0))


@pytest.mark.parametrize("symmetry", [math.pi / 2, math.pi, math.pi / 3, math.pi / 6])
def test_grasp_yaw_aligns_fingers_with_the_object_axis(symmetry):
    rng = np.random.default_rng(1)
    for _ in range(100):
        obj_yaw, cur = rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 2.5)
        y = grasp_yaw(obj_yaw, symmetry, cur)
        assert YAW_WINDOW[0] <= y < YAW_WINDOW[1]
        # Fingers close along (-sin y, cos y): the object's x axis, up to the symmetry (which divides pi).
        k = (y + math.pi / 2 - obj_yaw) / symmetry
        assert abs(k - round(k)) < 1e-9
        assert abs(y - cur) <= symmetry / 2 + 1e-9 or not (YAW_WINDOW[0] + symmetry <= cur < YAW_WINDOW[1] - symmetry)


def test_servo_action_is_bounded_and_points_at_the_target():
    a = servo_action([0.4, -0.2, 0.9], [0, 0, 0], [0.5, -0.2, 0.8], 0.3, close=True)
    assert a.shape == (7,) and np.all(np.abs(a) <= 1.0) and a[6] == 1.0
    assert a[0] == pytest.approx(1.0) and a[2] == pytest.approx(-1.0) and a[5] > 0
    near = servo_action([0.4, -0.2, 0.9], [0, 0, 0], [0.401, -0.2, 0.9], 0.0, close=False)
    assert near[0] == pytest.approx(0.05) and near[6] == -1.0


def test_objects_start_wholly_on_the_table():
    from rover_drake.tasks.base import TABLE_X, TABLE_Y

    for name, cond in task_conditions():
        for seed in SEEDS:
            for o in get_task(name).sample_scene(seed, cond).objects:
                r = 0.065  # the largest footprint radius (the large bowl's 6.3 cm)
                assert TABLE_X[0] + r < o.position[0] < TABLE_X[1] - r, (name, cond, seed, o.name)
                assert TABLE_Y[0] + r < o.position[1] < TABLE_Y[1] - r, (name, cond, seed, o.name)


def test_every_seed_gets_a_layout():
    """Every seed gets a layout that holds: inside its condition's region, the clearance discs apart, the objects
    the task needs present and the target and the instruction naming them."""
    # Seeds 53 (seen) and 138 (unseen_object) of pick_place once ran out of rejection-sampling tries.
    from rover_drake.tasks import pick_place, push_button, stack_bowls

    clearance = {("block", None): pick_place.BLOCK_CLEARANCE, ("target", None): pick_place.SQUARE_CLEARANCE,
                 ("panel", None): push_button.PANEL_CLEARANCE, ("bowl", "large"): stack_bowls.LARGE_CLEARANCE,
                 ("bowl", "small"): stack_bowls.SMALL_CLEARANCE}
    kinds = {"pick_place": ["block", "block", "target", "target"], "push_button": ["panel", "panel"],
             "stack_bowls": ["bowl", "bowl"]}
    roles = {"pick_place": {"object": "block", "place": "target"}, "push_button": {"object": "panel"},
             "stack_bowls": {"object": "bowl", "place": "bowl"}}

    def radius(o):
        return clearance.get((o.kind, o.shape), clearance.get((o.kind, None)))

    for name in ("pick_place", "push_button", "stack_bowls"):
        task = get_task(name)
        for condition in task.conditions:
            reg = UNSEEN_POSITION_REGION if condition == "unseen_position" else SEEN_REGION
            for seed in range(200):
                scene = task.sample_scene(seed, condition)
                where = (name, condition, seed)
                objs = scene.objects
                assert sorted(o.kind for o in objs) == sorted(kinds[name]), where
                assert len({o.name for o in objs}) == len(objs), where
                for o in objs:
                    assert reg.contains(o.position[:2]), (*where, o.name)
                for i in range(len(objs)):
                    for j in range(i):
                        d = np.linalg.norm(np.subtract(objs[i].position[:2], objs[j].position[:2]))
                        assert d >= radius(objs[i]) + radius(objs[j]), (*where, objs[i].name, objs[j].name, d)
                assert set(scene.target) == set(roles[name]), where
                named = {role: scene.object(n) for role, n in scene.target.items()}  # KeyError if absent
                assert all(named[r].kind == k for r, k in roles[name].items()), where
                assert len({o.name for o in named.values()}) == len(named), where
                for o in named.values():
                    assert o.color in scene.instruction, (*where, o.name, scene.instruction)
