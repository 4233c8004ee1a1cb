"""The locator verifier: its camera geometry, its checkpoint folder, the shipped one finding things in rendered
frames (and following the words), and its PRM interface in RoVer's loop."""

import json
import shutil

import numpy as np
import pytest
import torch

from rover_drake.paths import checkpoints_dir
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import LocatorCache, LocatorVerifier, TablePlane
from scene_frames import first_observation

SHIPPED = checkpoints_dir() / "locator"


@pytest.fixture(scope="module")
def shipped():
    return LocatorVerifier.from_pretrained(SHIPPED)


def test_pixels_and_table_points_round_trip_through_the_scenario_camera():
    plane = TablePlane(LocatorConfig.from_scenario())
    xy = np.array([[0.46, -0.26], [0.62, -0.05], [0.33, -0.48]])  # seen centre, two unseen-position corners
    uv = plane.pixel_of(xy)
    assert np.all((uv > 0) & (uv < 128))
    np.testing.assert_allclose(plane.table_of(torch.tensor(uv)).numpy(), xy, atol=1e-9)
    # the shipped checkpoint maps pixels as the packaged scenario's camera does
    cfg = json.loads((SHIPPED / "config.json").read_text())
    ref = LocatorConfig.from_scenario().to_dict()
    for key in ("camera_rotation", "camera_position", "focal", "principal_point", "image_size", "plane_z"):
        np.testing.assert_allclose(cfg[key], ref[key], atol=1e-12, err_msg=key)


def test_checkpoint_round_trip_and_clear_errors(tmp_path):
    torch.manual_seed(0)
    model = LocatorVerifier(LocatorConfig.from_scenario(tasks=["stack_bowls"], width=16, head_width=32)).eval()
    model.save_pretrained(tmp_path / "loc")
    again = LocatorVerifier.from_pretrained(tmp_path / "loc")
    img = np.random.default_rng(0).integers(0, 255, (2, 128, 128, 3), dtype=np.uint8)
    state = np.zeros((2, 8), np.float32)
    a = model.estimate(img, ["stack the red bowl in the blue bowl"] * 2, state, np.zeros(2, int))
    b = again.estimate(img, ["stack the red bowl in the blue bowl"] * 2, state, np.zeros(2, int))
    assert a[0].shape == (2, 2, 2) and a[1].shape == (2, 6)
    np.testing.assert_array_equal(a[1], b[1])
    with pytest.raises(ValueError, match=r"uint8 \[B, 128, 128, 3\]"):
        model.estimate(img[:, :64], ["x"] * 2, state, np.zeros(2, int))
    with pytest.raises(ValueError, match="one instruction per frame"):
        model.estimate(img, ["x"], state, np.zeros(2, int))
    with pytest.raises(ValueError, match="knows the tasks"):
        model.for_task("pick_place")
    cfg = json.loads((tmp_path / "loc" / "config.json").read_text())
    shutil.copytree(tmp_path / "loc", tmp_path / "bad")
    (tmp_path / "bad" / "config.json").write_text(json.dumps({**cfg, "kind": "prm"}))
    with pytest.raises(ValueError, match="kind must be 'locator'"):
        LocatorVerifier.from_pretrained(tmp_path / "bad")
    (tmp_path / "bad" / "config.json").write_text(json.dumps({**cfg, "width": 32}))
    with pytest.raises(ValueError, match="wrong shapes"):
        LocatorVerifier.from_pretrained(tmp_path / "bad")
    from safetensors.torch import load_file, save_file

    from rover_drake.checkpoints import CheckpointError

    weights = (tmp_path / "loc" / "model.safetensors").read_bytes()
    (tmp_path / "bad" / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "bad" / "model.safetensors").write_bytes(weights[: len(weights) // 2])  # an interrupted copy
    with pytest.raises(CheckpointError, match=r"model\.safetensors is corrupt or not a safetensors file"):
        LocatorVerifier.from_pretrained(tmp_path / "bad")
    state = load_file(str(tmp_path / "loc" / "model.safetensors"))
    name = next(k for k, v in state.items() if v.is_floating_point())
    state[name][(0,) * state[name].dim()] = float("inf")
    save_file(state, str(tmp_path / "bad" / "model.safetensors"))
    with pytest.raises(CheckpointError, match=rf"weights in .*bad contain NaN/inf \(e\.g\. \['{name}'\]\)"):
        LocatorVerifier.from_pretrained(tmp_path / "bad")


@pytest.mark.parametrize("condition", ["seen", "unseen_position"])
def test_the_shipped_locator_finds_the_named_bowl_and_follows_the_words(shipped, condition):
    """stack_bowls first frames of val scenes: both points within 2 cm, and with the two colours swapped in the
    words, the two bowls trade roles (each point within 3 cm of the other bowl). An untrained locator misses by 10-16
    cm."""
    for seed in (50050, 50051):
        obs, scene = first_observation("stack_bowls", condition, seed)
        small, large = scene.object(scene.target["object"]), scene.object(scene.target["place"])
        truth = np.array([small.position[:2], large.position[:2]])
        text = scene.instruction
        swapped = text.replace(small.color, "\0").replace(large.color, small.color).replace("\0", large.color)
        pts, _ = shipped.estimate(np.stack([obs["overhead"]] * 2), [text, swapped], np.stack([obs["state"]] * 2),
                                  np.full(2, shipped.task_index("stack_bowls")))
        assert np.linalg.norm(pts[0] - truth, axis=1).max() < 0.02, (seed, text, pts[0], truth)
        assert np.linalg.norm(pts[1] - truth[::-1], axis=1).max() < 0.03, (seed, swapped, pts[1], truth)


def _keypoint_errors(shipped, task, seed, condition):
    """Per word form (own, swapped roles): the larger of the two points' errors (m) against the objects those words
    name (push_button's button is its own place)."""
    from rover_drake.tasks import get_task

    obs, scene = first_observation(task, condition, seed)
    roles = ("object", "place") if "place" in scene.target else ("object", "object")
    text, target = get_task(task).swapped_roles(scene)
    pts, _ = shipped.estimate(np.stack([obs["overhead"]] * 2), [scene.instruction, text],
                              np.stack([obs["state"]] * 2), np.full(2, shipped.task_index(task)))
    errors = []
    for p, named in zip(pts, (scene.target, target)):
        truth = np.array([scene.object(named[r]).position[:2] for r in roles])
        errors.append(float(np.linalg.norm(p - truth, axis=1).max()))
    return errors


@pytest.mark.parametrize("task", ["pick_place", "push_button"])
def test_the_shipped_locator_finds_the_named_things_of_the_other_tasks(shipped, task):
    """First frames of val scenes, under the own and the swapped-roles words. Seen positions: both points within
    2.5 cm (measured at most 1.8 cm). Unseen positions are harder (measured: 9 of 12 estimates within 5 cm on each
    task, the median 1.2 cm on pick_place and 0.9 cm on push_button; a miss there is the rival object's place, up
    to 35 cm), so they are held to the median and to two thirds within 5 cm."""
    for seed in (50050, 50051):
        errs = _keypoint_errors(shipped, task, seed, "seen")
        assert max(errs) < 0.025, (task, seed, errs)
    unseen = [e for seed in range(50050, 50056) for e in _keypoint_errors(shipped, task, seed, "unseen_position")]
    assert np.median(unseen) < 0.02 and np.mean(np.array(unseen) < 0.05) >= 2 / 3, (task, np.round(unseen, 3))


def test_the_scorer_steers_the_mean_and_refuses_to_score_unconditioned(shipped):
    obs, _ = first_observation("push_button", "seen", 50052)
    scorer = shipped.for_task("push_button")
    cache = scorer.pre_encode(obs)
    assert isinstance(cache, LocatorCache) and cache.target is None and np.all(np.abs(cache.estimate) <= 1)
    with pytest.raises(ValueError, match="condition"):
        scorer.score(cache, np.zeros((3, 7)))
    proposals = np.zeros((8, 7))
    proposals[:, 2] = np.linspace(-0.4, 0.0, 8)  # the DP descends in place: no x, y motion to agree with
    cond = scorer.condition(cache, proposals)
    np.testing.assert_allclose(cond.target[:2], cache.estimate[:2])  # gain 1: x, y from the estimate
    np.testing.assert_allclose(cond.target[2:], proposals[:, 2:6].mean(0))
    r, d = scorer.score(cond, np.concatenate([proposals, [[*cond.target, 1.0]]]))
    assert int(np.argmax(r)) == 8 and d.shape == (9, 6)
    with pytest.raises(ValueError, match="needs obs\\['overhead'\\]"):
        scorer.pre_encode({k: v for k, v in obs.items() if k != "overhead"})
    with pytest.raises(ValueError, match="fp32 only"):
        scorer.set_dtype("bf16")


def test_a_non_finite_estimate_is_a_refusal_not_an_action(shipped, monkeypatch):
    """A NaN estimate raises FloatingPointError, which the selector counts as a refusal and falls back from."""
    obs, _ = first_observation("push_button", "seen", 50052)
    scorer = shipped.for_task("push_button")
    monkeypatch.setattr(shipped, "estimate", lambda *a: (np.zeros((1, 2, 2)), np.full((1, 6), np.nan)))
    with pytest.raises(FloatingPointError, match="not finite"):
        scorer.pre_encode(obs)


def test_make_verifier_loads_a_locator_folder_bound_to_the_task():
    from rover_drake.rollout.settings import LoopSettings, make_verifier

    scorer, what = make_verifier(LoopSettings(task="stack_bowls", verifier=str(SHIPPED)))
    assert scorer.task == "stack_bowls" and "locator verifier" in what
    assert scorer.config.sigma_base == 0.1
    with pytest.raises(ValueError, match="own rule"):
        make_verifier(LoopSettings(task="stack_bowls", verifier=str(SHIPPED), consensus_prior=0.5))
