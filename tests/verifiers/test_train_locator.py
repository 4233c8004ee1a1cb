"""`rover-drake train-locator`: its rows from real episodes, its schedule, and a run that resumes exactly."""

import json

import numpy as np
import pytest
import torch

import rover_drake.verifiers.locator.train_locator as tl
from rover_drake.cli import main as cli_main
from rover_drake.data import EpisodeDataset
from rover_drake.data.writer import open_dataset, write_episode
from rover_drake.verifiers.factory import checkpoint_kind
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.locator_data import load_locator_rows
from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier, word_ids
from rover_drake.rollout.collect import collect
from rover_drake.tasks import get_task
from rover_drake.tasks.base import Scene


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """Scripted-expert episodes as `collect` writes them (with object poses): two pick_place, one push_button."""
    root = tmp_path_factory.mktemp("locator_data")
    collect("pick_place", "seen", 2, root / "pp", seed=10, progress=False)
    collect("push_button", "seen", 1, root / "pb", seed=10, progress=False)
    return [root / "pp", root / "pb"]


@pytest.fixture(scope="module")
def config():
    return LocatorConfig.from_scenario(width=8, text_width=16, word_dim=8, head_width=16)


def test_one_cycle_rises_then_falls_to_almost_nothing():
    lrs = [tl.one_cycle_lr(s, 100, 1e-3, 0.1) for s in range(101)]
    assert lrs[0] == pytest.approx(1e-3 / 25) and lrs[10] == pytest.approx(1e-3)
    assert all(a < b for a, b in zip(lrs[:10], lrs[1:11])) and all(a > b for a, b in zip(lrs[10:], lrs[11:]))
    assert lrs[100] == pytest.approx(1e-3 / 25e4)


def test_rows_are_where_the_named_things_are_and_the_swapped_words_name_the_rivals(folders, config):
    rows = load_locator_rows(folders, config, stride=2, swap_stride=3)
    ds = EpisodeDataset(folders[0])
    ep = ds[1]
    a, scene = ep.arrays(), Scene.from_dict(ep.meta["scene"])
    names = [o.name for o in scene.objects]
    mine = np.flatnonzero(rows.episode == 1)
    own, swapped = mine[rows.labelled[mine]], mine[~rows.labelled[mine]]
    ticks = np.arange(0, ep.meta["steps"], 2)
    assert len(own) == len(ticks) and len(swapped) == len(np.arange(0, ep.meta["steps"], 3))
    np.testing.assert_array_equal(rows.points[own, 0], a["object_xyz"][ticks, names.index(scene.target["object"]), :2])
    np.testing.assert_array_equal(rows.points[own, 1], a["object_xyz"][ticks, names.index(scene.target["place"]), :2])
    np.testing.assert_array_equal(rows.action[own], np.clip(a["action"][ticks, :6], -1, 1))
    np.testing.assert_array_equal(rows.image[own], a["overhead"][ticks])
    # the named block moves in the gripper: its label follows it, not where it started
    assert np.linalg.norm(rows.points[own[-1], 0] - rows.points[own[0], 0]) > 0.05
    text, target = get_task("pick_place").swapped_roles(scene)
    rival, rival_place = names.index(target["object"]), names.index(target["place"])
    assert {target["object"], target["place"]}.isdisjoint(scene.target.values())  # the rivals, not the named
    np.testing.assert_array_equal(rows.points[swapped, 0], a["object_xyz"][::3, rival, :2])
    np.testing.assert_array_equal(rows.points[swapped, 1], a["object_xyz"][::3, rival_place, :2])
    assert np.isnan(rows.action[swapped]).all()
    # the swapped rows carry the swapped sentence's words (naming the rivals), the own rows the instruction's
    rival_block, rival_square = scene.object(target["object"]), scene.object(target["place"])
    assert f"{rival_block.color} " in text and f"{rival_square.color} square" in text
    np.testing.assert_array_equal(rows.words[swapped], np.tile(word_ids(text, config), (len(swapped), 1)))
    np.testing.assert_array_equal(rows.words[own], np.tile(word_ids(scene.instruction, config), (len(own), 1)))
    assert not np.array_equal(rows.words[swapped[0]], rows.words[own[0]])
    pb = rows.task == config.tasks.index("push_button")
    np.testing.assert_array_equal(rows.points[pb, 0], rows.points[pb, 1])  # the button is its own place
    train, held = rows.split(0.34, seed=0)
    assert set(np.unique(train.episode)).isdisjoint(np.unique(held.episode)) and len(train) + len(held) == len(rows)


def test_folders_without_object_poses_or_of_unknown_tasks_are_refused(folders, config, tmp_path):
    src = EpisodeDataset(folders[1])[0]
    root = open_dataset(tmp_path / "old", {"task": "push_button", "condition": "seen", "seed": 10,
                                           "image_size": [128, 128]})
    write_episode(root, 0, src.meta, {k: v for k, v in src.arrays().items() if not k.startswith("object_")})
    with pytest.raises(ValueError, match="records no object poses"):
        load_locator_rows([root], config)
    with pytest.raises(ValueError, match="task 'push_button' is not one of the locator's"):
        load_locator_rows([folders[1]], LocatorConfig.from_scenario(tasks=["pick_place"]))
    with pytest.raises(ValueError, match="swap_stride must be an integer"):
        load_locator_rows(folders, config, swap_stride=-1)


def _weights(folder):
    return LocatorVerifier.from_pretrained(folder).state_dict()


def test_an_interrupted_run_resumes_to_the_same_verifier(folders, config, tmp_path, monkeypatch):
    tc = tl.LocatorTrainConfig(epochs_locator=2, epochs_head=3, batch_locator=16, batch_head=32, val_fraction=0.34)
    whole = tl.train_locator(folders, tmp_path / "whole", tc, config, progress=False)
    assert checkpoint_kind(tmp_path / "whole" / "final") == "locator"
    for k, v in _weights(tmp_path / "whole" / "final").items():
        torch.testing.assert_close(v, whole.state_dict()[k], rtol=0, atol=0)
    log = [json.loads(line) for line in (tmp_path / "whole" / "metrics.jsonl").read_text().splitlines()]
    assert [(r["stage"], r["epoch"]) for r in log] == [("locator", 1), ("locator", 2), ("head", 1), ("head", 2),
                                                      ("head", 3)]
    per_task = json.loads((tmp_path / "whole" / "val_by_task.json").read_text())
    assert set(per_task) >= {"all"} and np.isfinite(per_task["all"]["object_cm"])
    torch.manual_seed(tc.seed)
    start = LocatorVerifier(config).state_dict()  # what the run started from: training changed both parts
    assert not torch.equal(whole.state_dict()["loc.kp.weight"], start["loc.kp.weight"])
    assert not torch.equal(whole.state_dict()["head.net.0.weight"], start["head.net.0.weight"])

    real_save, saves = tl.save_training_checkpoint, []

    def save_then_die(folder, model, optimizer, state):
        real_save(folder, model, optimizer, state)
        saves.append(state)
        if (state["stage"], state["epoch"]) in (("locator", 1), ("head", 2)):
            raise KeyboardInterrupt  # killed after a checkpoint, once in each stage

    monkeypatch.setattr(tl, "save_training_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        tl.train_locator(folders, tmp_path / "cut", tc, config, progress=False)
    with pytest.raises(FileExistsError, match="already holds a run"):
        tl.train_locator(folders, tmp_path / "cut", tc, config, progress=False)
    with pytest.raises(KeyboardInterrupt):
        tl.train_locator(folders, tmp_path / "cut", resume=True, progress=False)
    tl.train_locator(folders, tmp_path / "cut", resume=True, progress=False)
    assert [(s["stage"], s["epoch"]) for s in saves] == [("locator", 1), ("locator", 2), ("head", 1), ("head", 2),
                                                        ("head", 3)]  # each epoch trained once
    ref = _weights(tmp_path / "whole" / "final")
    for k, v in _weights(tmp_path / "cut" / "final").items():
        torch.testing.assert_close(v, ref[k], rtol=0, atol=0, msg=k)


def test_cli_names_what_is_wrong(folders, tmp_path, capsys):
    assert cli_main(["train-locator", "--data", str(folders[0]), "--out", str(tmp_path / "r"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert cli_main(["train-locator", "--data", str(folders[0]), "--out", str(tmp_path / "r"), "--resume",
                     "--epochs-head", "5"]) == 2
    assert "--resume continues the run as it was configured" in capsys.readouterr().err


def test_held_out_metrics_measure_the_located_points_against_the_labels(folders, config):
    rows = load_locator_rows(folders, config, stride=3, swap_stride=4)
    model = LocatorVerifier(config).eval()
    exact = tl.held_out_metrics(model, rows, located=rows.points.astype(np.float64))
    assert {"pick_place", "push_button", "all"} <= set(exact)
    for m in exact.values():
        assert m["object_cm"] == 0 and m["place_cm"] == 0 and m["xy_err"] == pytest.approx(m["xy_err_true_points"])
    lab = rows.labelled
    assert exact["all"]["xy_err_zero"] == pytest.approx(np.linalg.norm(rows.action[lab, :2], axis=1).mean())
    assert exact["all"]["swapped_object_cm"] == 0 and exact["all"]["rows"] == len(rows)
    off = rows.points.astype(np.float64)
    off[~lab, 0, 0] += 0.05  # the swapped rows' object 5 cm off, the own rows exact
    shifted = tl.held_out_metrics(model, rows, located=off)["all"]
    assert shifted["swapped_object_cm"] == pytest.approx(5.0, abs=1e-3) and shifted["object_cm"] == 0


def test_hue_rotation_reaches_the_locator_loss_as_rotated_frames_with_matching_words(folders, tmp_path, monkeypatch):
    config = LocatorConfig.from_scenario(width=8, text_width=16, word_dim=8, head_width=16, colour_grounding="replace")
    seen, real_loss = [], tl.locator_loss

    def spy(model, image, words, points):
        seen.append((image.detach().clone(), words.clone()))
        return real_loss(model, image, words, points)

    monkeypatch.setattr(tl, "locator_loss", spy)
    tc = tl.LocatorTrainConfig(epochs_locator=1, epochs_head=1, batch_locator=16, batch_head=32, val_fraction=0.34)
    tl.train_locator(folders, tmp_path / "plain", tc, config, progress=False)
    plain, seen[:] = list(seen), []
    tl.train_locator(folders, tmp_path / "hue", tl.LocatorTrainConfig(**{**tc.__dict__, "hue_rotation": 1.0}),
                     config, progress=False)
    assert len(seen) == len(plain) > 0
    for (img, words), (img0, words0) in zip(seen, plain):
        colour = words0 >= config.word_buckets
        assert colour.any() and torch.equal(words[~colour], words0[~colour])  # only colour words change
        assert (words[colour] != words0[colour]).float().mean() > 0.5  # almost every angle renames the colour
        # a pixel's brightness (its mean over channels) survives a rotation about the grey axis, clipping aside
        lo, hi = img0.min(1).values, img0.max(1).values
        inside = (hi - lo < 0.1) & (lo > 0.1) & (hi < 0.9)  # near grey: never clipped
        torch.testing.assert_close(img.mean(1)[inside], img0.mean(1)[inside], atol=1e-5, rtol=0)
        assert (img - img0).abs().amax() > 0.1
