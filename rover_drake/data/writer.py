"""Writes episodes atomically: a hidden temp folder, then one rename. Pure numpy, no Drake."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from rover_drake.data.format import (
    ARRAY_SPECS,
    EPISODE_RE,
    FORMAT_NAME,
    FORMAT_VERSION,
    OBJECT_POSE_SPECS,
    REJECTED_RE,
    TMP_PREFIX,
    check_arrays,
    check_meta,
    episode_dirname,
    rejected_filename,
    scene_object_count,
)


def _write_json(path: Path, obj) -> None:
    with open(path, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())


def open_dataset(root: str | Path, header: dict) -> Path:
    """Create `root` with `dataset.json` = header, or check that an existing one matches (a resumed run).

    Leftover temp folders from an interrupted run are removed: they never held a finished episode (so two runs
    must not write into one folder at the same time).
    Raises ValueError when root holds a different dataset (any header key differs or is missing on one side).
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    header = {"format": FORMAT_NAME, "version": FORMAT_VERSION, **header}
    path = root / "dataset.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not valid JSON ({exc}); remove it or choose another --out") from exc
        diff = {k: (old.get(k), header.get(k)) for k in {**old, **header} if old.get(k) != header.get(k)}
        if diff:
            what = "; ".join(f"{k}: folder has {a!r}, this run {b!r}" for k, (a, b) in diff.items())
            raise ValueError(f"{root} holds a different dataset ({what}); choose another --out")
    else:
        _write_json(path, header)
    for child in root.iterdir():
        if child.name.startswith(TMP_PREFIX):
            if child.is_dir():
                shutil.rmtree(child, ignore_errors=True)
            else:
                child.unlink(missing_ok=True)
    return root


def done_indices(root: str | Path) -> set[int]:
    """Episode indices already finished in root: kept folders and rejected records."""
    out = set()
    for child in Path(root).iterdir():
        m = EPISODE_RE.match(child.name) or REJECTED_RE.match(child.name)
        if m:
            out.add(int(m.group(1)))
    return out


def write_episode(root: str | Path, index: int, meta: dict, arrays: dict) -> Path:
    """Write episode `index` (meta.json + steps.npz) into root atomically; returns its folder.

    `arrays` holds the fields of `format.ARRAY_SPECS`, each with leading dimension meta["steps"], and optionally
    the object poses of `format.OBJECT_POSE_SPECS` (one row per object of meta["scene"]).
    """
    root = Path(root)
    where = f"episode {index}"
    check_meta(meta, where)
    arrays = {k: np.ascontiguousarray(arrays[k]) for k in (*ARRAY_SPECS, *OBJECT_POSE_SPECS) if k in arrays}
    check_arrays(arrays, meta["steps"], meta["image_size"], where, n_objects=scene_object_count(meta))
    final = root / episode_dirname(index)
    if final.exists():
        raise FileExistsError(f"{final} already exists; episodes are never overwritten")
    tmp = root / f"{TMP_PREFIX}{index:06d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        with open(tmp / "steps.npz", "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        _write_json(tmp / "meta.json", meta)
        os.rename(tmp, final)  # atomic on one filesystem: the episode appears whole or not at all
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def write_rejected(root: str | Path, index: int, meta: dict) -> Path:
    """Record that episode `index` was run and not kept (so a resumed run skips it)."""
    root = Path(root)
    check_meta(meta, f"episode {index}")
    path = root / rejected_filename(index)
    tmp = root / f"{TMP_PREFIX}{index:06d}_{os.getpid()}.json"
    _write_json(tmp, meta)
    os.rename(tmp, path)
    return path
