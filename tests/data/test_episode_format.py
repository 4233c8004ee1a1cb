"""The episode format: atomic writes, resumable folders, the reader and its errors. Pure numpy."""

import json

import numpy as np
import pytest

from rover_drake.data.format import TMP_PREFIX
from rover_drake.data.reader import EpisodeDataset
from rover_drake.data.writer import done_indices, open_dataset, write_episode, write_rejected

HW = (6, 8)
HEADER = {"task": "pick_place", "condition": "seen", "seed": 0, "image_size": list(HW)}


def fake_episode(T: int, seed: int):
    rng = np.random.default_rng(seed)
    arrays = {
        "overhead": rng.integers(0, 255, (T, *HW, 3), dtype=np.uint8),
        "wrist": rng.integers(0, 255, (T, *HW, 3), dtype=np.uint8),
        "state": rng.normal(size=(T, 8)).astype(np.float32),
        "action": rng.uniform(-1, 1, (T, 7)).astype(np.float32),
        "time": np.arange(T) * 0.1,
    }
    meta = {"task": "pick_place", "condition": "seen", "seed": seed, "instruction": f"put block {seed} away",
            "steps": T, "success": True, "image_size": list(HW)}
    return meta, arrays


def test_round_trip_and_iter_steps(tmp_path):
    root = open_dataset(tmp_path / "d", HEADER)
    written = {}
    for i, T in [(0, 3), (2, 5)]:
        meta, arrays = fake_episode(T, i)
        write_episode(root, i, meta, arrays)
        written[i] = arrays
    write_rejected(root, 1, {**fake_episode(2, 1)[0], "success": False})
    assert done_indices(root) == {0, 1, 2}
    ds = EpisodeDataset(root)
    assert [e.index for e in ds] == [0, 2] and ds.rejected == [1] and ds.num_steps == 8
    for ep in ds:
        a = ep.arrays()
        for k, v in written[ep.index].items():
            np.testing.assert_array_equal(a[k], v)
    samples = list(ds.iter_steps())
    assert len(samples) == 8
    s = samples[4]  # episode 2, step 1
    assert (s["episode"], s["step"]) == (2, 1)
    assert s["instruction"] == "put block 2 away" and s["time"] == pytest.approx(0.1)
    np.testing.assert_array_equal(s["wrist"], written[2]["wrist"][1])
    np.testing.assert_array_equal(s["action"], written[2]["action"][1])
    assert s["overhead"].dtype == np.uint8 and s["state"].shape == (8,)


def test_episodes_are_never_overwritten(tmp_path):
    root = open_dataset(tmp_path, HEADER)
    meta, arrays = fake_episode(2, 0)
    write_episode(root, 0, meta, arrays)
    with pytest.raises(FileExistsError, match="never overwritten"):
        write_episode(root, 0, meta, arrays)


def test_writer_rejects_mismatched_arrays(tmp_path):
    root = open_dataset(tmp_path, HEADER)
    meta, arrays = fake_episode(3, 0)
    with pytest.raises(ValueError, match=r"state has shape \(2, 8\), expected \(3, 8\)"):
        write_episode(root, 0, meta, {**arrays, "state": arrays["state"][:2]})
    with pytest.raises(ValueError, match="action has dtype float64, expected float32"):
        write_episode(root, 0, meta, {**arrays, "action": arrays["action"].astype(np.float64)})
    bad = arrays["action"].copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="action holds NaN"):
        write_episode(root, 0, meta, {**arrays, "action": bad})
    with pytest.raises(ValueError, match="missing array 'wrist'"):
        write_episode(root, 0, meta, {k: v for k, v in arrays.items() if k != "wrist"})
    with pytest.raises(ValueError, match="meta is missing instruction"):
        write_episode(root, 0, {k: v for k, v in meta.items() if k != "instruction"}, arrays)
    assert list(root.iterdir()) == [root / "dataset.json"]  # nothing half-written was left behind


def test_object_poses_are_optional_but_checked(tmp_path):
    root = open_dataset(tmp_path, HEADER)
    meta, arrays = fake_episode(3, 0)
    meta["scene"] = {"objects": [{"name": "a"}, {"name": "b"}]}
    poses = {"object_xyz": np.zeros((3, 2, 3), np.float32), "object_yaw": np.zeros((3, 2), np.float32)}
    with pytest.raises(ValueError, match="object poses need both object_xyz and object_yaw"):
        write_episode(root, 0, meta, {**arrays, "object_xyz": poses["object_xyz"]})
    with pytest.raises(ValueError, match=r"object_xyz has shape \(3, 3, 3\), expected \(3, 2, 3\)"):
        write_episode(root, 0, meta, {**arrays, **poses, "object_xyz": np.zeros((3, 3, 3), np.float32)})
    bad = {**poses, "object_yaw": np.full((3, 2), np.nan, np.float32)}
    with pytest.raises(ValueError, match="object_yaw holds NaN"):
        write_episode(root, 0, meta, {**arrays, **bad})
    poses["object_xyz"][:, 1] = [0.4, -0.2, 0.75]
    write_episode(root, 0, meta, {**arrays, **poses})
    write_episode(root, 1, meta, arrays)  # without: as written before poses were recorded
    ds = EpisodeDataset(root)
    np.testing.assert_array_equal(ds[0].arrays()["object_xyz"], poses["object_xyz"])
    assert "object_xyz" not in ds[1].arrays()


def test_a_rerun_into_another_dataset_is_refused(tmp_path):
    open_dataset(tmp_path, HEADER)
    with pytest.raises(ValueError, match="condition: folder has 'seen', this run 'unseen_object'"):
        open_dataset(tmp_path, {**HEADER, "condition": "unseen_object"})
    (tmp_path / "dataset.json").write_text("{not json")
    with pytest.raises(ValueError, match="dataset.json is not valid JSON"):
        open_dataset(tmp_path, HEADER)


def test_leftover_temp_folder_is_ignored_then_cleaned(tmp_path):
    root = open_dataset(tmp_path, HEADER)
    meta, arrays = fake_episode(2, 0)
    write_episode(root, 0, meta, arrays)
    # What a killed writer leaves: a temp folder with half an episode in it.
    tmp = root / f"{TMP_PREFIX}000001_999"
    tmp.mkdir()
    (tmp / "steps.npz").write_bytes(b"PK\x03\x04 half a zip")
    assert [e.index for e in EpisodeDataset(root)] == [0]
    assert done_indices(root) == {0}
    open_dataset(root, HEADER)  # a resumed run clears it
    assert not tmp.exists()


def test_corrupt_files_give_clear_errors(tmp_path):
    root = open_dataset(tmp_path, HEADER)
    meta, arrays = fake_episode(3, 0)
    ep = write_episode(root, 0, meta, arrays)
    (ep / "steps.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"steps.npz is corrupt: cannot read it as a numpy .npz"):
        EpisodeDataset(root)[0].arrays()

    ep1 = write_episode(root, 1, *fake_episode(3, 1))
    (ep1 / "meta.json").write_text('{"task": "pick_place", "steps": 3')
    with pytest.raises(ValueError, match=r"episode_000001/meta.json is corrupt: not valid JSON"):
        EpisodeDataset(root)
    json.dump({**meta, "steps": 4}, open(ep1 / "meta.json", "w"))
    with pytest.raises(ValueError, match=r"overhead has shape \(3, 6, 8, 3\), expected \(4, 6, 8, 3\)"):
        EpisodeDataset(root)[1].arrays()
    json.dump({**meta, "condition": "unseen_position"}, open(ep1 / "meta.json", "w"))
    with pytest.raises(ValueError, match="condition is 'unseen_position' but .*dataset.json says 'seen'"):
        EpisodeDataset(root)
    (ep1 / "meta.json").unlink()
    with pytest.raises(ValueError, match="meta.json is missing"):
        EpisodeDataset(root)


def test_missing_folder_raises(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        EpisodeDataset(tmp_path / "nope")
