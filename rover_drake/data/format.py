"""The on-disk episode format (see rover_drake/data/README.md). Pure numpy, no Drake.

    DIR/
      dataset.json              task, condition, base seed, image size: a rerun must match it
      episode_000000/           one folder per kept episode i (seed = base seed + i)
        meta.json               task, condition, seed, instruction, steps, success, image size, scene
        steps.npz               overhead, wrist [T,H,W,3] u8; state [T,8] f32; action [T,7] f32; time [T] f64
                                (+ object_xyz [T,n,3], object_yaw [T,n] f32: every scene object, where it is now)
      episode_000001.rejected.json   meta of an attempted episode that was not kept (expert failed)

An episode is written to a hidden temporary folder and renamed into place, so a reader never sees half of one.
"""

from __future__ import annotations

import re

import numpy as np

from rover_drake.interfaces import ACTION_DIM, STATE_DIM

FORMAT_NAME = "rover-drake-episodes"
FORMAT_VERSION = 1

EPISODE_RE = re.compile(r"^episode_(\d{6})$")
REJECTED_RE = re.compile(r"^episode_(\d{6})\.rejected\.json$")
TMP_PREFIX = ".tmp_episode_"

META_KEYS = ("task", "condition", "seed", "instruction", "steps", "success", "image_size")
# name -> (dtype, trailing shape given (H, W)); the leading dimension is the number of steps T.
ARRAY_SPECS = {
    "overhead": (np.uint8, lambda hw: (hw[0], hw[1], 3)),
    "wrist": (np.uint8, lambda hw: (hw[0], hw[1], 3)),
    "state": (np.float32, lambda hw: (STATE_DIM,)),
    "action": (np.float32, lambda hw: (ACTION_DIM,)),
    "time": (np.float64, lambda hw: ()),
}
# Optional: where each of the scene's n objects (meta["scene"]["objects"], in that order) is at the tick. Privileged,
# for learners' labels only (the locator verifier's); folders written before they existed lack them.
OBJECT_POSE_SPECS = {
    "object_xyz": (np.float32, lambda n: (n, 3)),
    "object_yaw": (np.float32, lambda n: (n,)),
}


def episode_dirname(index: int) -> str:
    if not isinstance(index, (int, np.integer)) or index < 0 or index > 999_999:
        raise ValueError(f"episode index must be an integer in [0, 999999], got {index!r}")
    return f"episode_{int(index):06d}"


def rejected_filename(index: int) -> str:
    return episode_dirname(index) + ".rejected.json"


def check_meta(meta: dict, where: str) -> None:
    """Raise ValueError naming `where` if meta lacks a field or holds one of the wrong type."""
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: meta must be a JSON object, got {type(meta).__name__}")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise ValueError(f"{where}: meta is missing {', '.join(missing)} (expected fields {', '.join(META_KEYS)})")
    size = meta["image_size"]
    if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, int) and v > 0 for v in size)):
        raise ValueError(f"{where}: image_size must be [height, width] positive integers, got {size!r}")
    if not isinstance(meta["steps"], int) or meta["steps"] < 1:
        raise ValueError(f"{where}: steps must be a positive integer, got {meta['steps']!r}")
    if not isinstance(meta["success"], bool):
        raise ValueError(f"{where}: success must be true or false, got {meta['success']!r}")
    if not isinstance(meta["instruction"], str) or not meta["instruction"]:
        raise ValueError(f"{where}: instruction must be a non-empty string")


def scene_object_count(meta: dict) -> int | None:
    """How many objects meta["scene"] lists (the object poses' second dimension); None without a scene."""
    scene = meta.get("scene")
    return len(scene["objects"]) if isinstance(scene, dict) and "objects" in scene else None


def check_arrays(arrays: dict, steps: int, image_size, where: str, n_objects: int | None = None) -> None:
    """Raise ValueError naming `where` unless `arrays` hold every field with T = steps and the right dtype/shape.
    The object poses are optional: both or neither, checked against `n_objects` (the scene's) where given."""
    hw = tuple(image_size)
    specs = {name: (dtype, trailing(hw)) for name, (dtype, trailing) in ARRAY_SPECS.items()}
    poses = [k for k in OBJECT_POSE_SPECS if arrays.get(k) is not None]
    if poses:
        if len(poses) != len(OBJECT_POSE_SPECS):
            raise ValueError(f"{where}: object poses need both {' and '.join(OBJECT_POSE_SPECS)}, got only {poses[0]}")
        n = int(np.shape(arrays["object_yaw"])[-1]) if n_objects is None else int(n_objects)
        specs.update({name: (dtype, trailing(n)) for name, (dtype, trailing) in OBJECT_POSE_SPECS.items()})
    for name, (dtype, trailing) in specs.items():
        if arrays.get(name) is None:
            raise ValueError(f"{where}: missing array {name!r} (expected {', '.join(ARRAY_SPECS)})")
        a = np.asarray(arrays[name])
        expected = (steps,) + trailing
        if a.shape != expected:
            raise ValueError(f"{where}: {name} has shape {a.shape}, expected {expected}")
        if a.dtype != dtype:
            raise ValueError(f"{where}: {name} has dtype {a.dtype}, expected {np.dtype(dtype)}")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise ValueError(f"{where}: {name} holds NaN or inf")
