"""The locator verifier's training rows, from episode folders that record where every object is (`object_xyz`).

Each kept tick (every `stride`-th) of each labelled episode gives one row: the overhead frame, the instruction's
word ids, the state, the expert's 6-D label, and the two points the locator learns, where the named object and its
place are at that tick (push_button's button is its own place). Every `swap_stride`-th tick also gives a swapped
row: the same frame under the task's `swapped_roles` words, labelled with the points those words name and no
action (NaN: the head does not train on it), so that only the words can move the estimate.

Shapes: R rows; image [R, S, S, 3] uint8 (absent with images=False); words [R, L] int64; state [R, 8] float32;
action [R, 6] float32; points [R, 2, 2] float32 table x, y; task, episode [R] int64.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from rover_drake.interfaces import POSE_DIM
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import POINTS, word_ids
from rover_drake.tasks import get_task
from rover_drake.tasks.base import Scene


@dataclass
class LocatorRows:
    words: np.ndarray
    state: np.ndarray
    action: np.ndarray
    points: np.ndarray
    task: np.ndarray
    episode: np.ndarray
    image: np.ndarray | None = None

    FIELDS = ("words", "state", "action", "points", "task", "episode", "image")

    def __len__(self) -> int:
        return len(self.state)

    @property
    def labelled(self) -> np.ndarray:
        """[R] bool: the rows with an expert label (not the swapped ones)."""
        return ~np.isnan(self.action[:, 0])

    def subset(self, idx: np.ndarray) -> "LocatorRows":
        return LocatorRows(**{k: None if getattr(self, k) is None else getattr(self, k)[idx] for k in self.FIELDS})

    def split(self, fraction: float, seed: int = 0) -> tuple["LocatorRows", "LocatorRows"]:
        """(training rows, held-out rows): `fraction` of the episodes, whole, held out."""
        eps = np.unique(self.episode)
        n = max(1, int(round(len(eps) * fraction)))
        if not 0 < fraction < 1 or n >= len(eps):
            raise ValueError(f"cannot hold out {fraction!r} of {len(eps)} episodes and keep some to train on; "
                             "need 0 < fraction < 1 and at least two episodes")
        held = np.isin(self.episode, np.random.default_rng(seed).choice(eps, n, replace=False))
        return self.subset(np.flatnonzero(~held)), self.subset(np.flatnonzero(held))


def target_points(scene: Scene, target: dict, object_xyz: np.ndarray) -> np.ndarray:
    """[T, n, 3] every scene object's position per tick -> [T, 2, 2] the x, y of the target's object and place."""
    names = [o.name for o in scene.objects]
    which = [names.index(target.get(role, target["object"])) for role in POINTS]
    return np.asarray(object_xyz, dtype=np.float32)[:, which, :2]


def load_locator_rows(folders: Sequence[str | Path], config: LocatorConfig, stride: int = 2, swap_stride: int = 6,
                      images: bool = True) -> LocatorRows:
    """The rows of every labelled episode in `folders` (see the module docstring); ValueError for a folder whose
    episodes do not record object poses, or of a task the config does not know."""
    return load_row_sets(folders, config, [(stride, swap_stride, images)])[0]


def load_row_sets(folders: Sequence[str | Path], config: LocatorConfig,
                  specs: Sequence[tuple[int, int, bool]]) -> list[LocatorRows]:
    """One `LocatorRows` per (stride, swap_stride, images) in `specs`, each episode read once for all of them
    (train-locator's locator rows and its head's every-tick rows). Episode ids agree across the sets."""
    from rover_drake.data import EpisodeDataset

    if not folders:
        raise ValueError("no episode folders given")
    for stride, swap_stride, _ in specs:
        for name, v in (("stride", stride), ("swap_stride", swap_stride)):
            if not isinstance(v, int) or v < 0 or (name == "stride" and v < 1):
                raise ValueError(f"{name} must be an integer >= {1 if name == 'stride' else 0} (0: no swapped "
                                 f"rows), got {v!r}")
    outs: list[dict[str, list]] = [{k: [] for k in LocatorRows.FIELDS} for _ in specs]
    eid = 0
    for folder in folders:
        for ep in EpisodeDataset(folder).labelled():
            meta = ep.meta
            if meta["task"] not in config.tasks:
                raise ValueError(f"{ep.path}: task {meta['task']!r} is not one of the locator's {config.tasks}")
            arrays = ep.arrays()
            if "object_xyz" not in arrays:
                raise ValueError(f"{ep.path} records no object poses (object_xyz): the locator's labels are where "
                                 "things are at each tick; collect its episodes with this version of `rover-drake "
                                 "collect`, which records them")
            scene, task = Scene.from_dict(meta["scene"]), get_task(meta["task"])
            swapped = task.swapped_roles(scene)
            steps = int(meta["steps"])
            for out, (stride, swap_stride, images) in zip(outs, specs):
                kinds = [(scene.instruction, scene.target, np.arange(0, steps, stride), True)]
                if swapped is not None and swap_stride:
                    kinds.append((swapped[0], swapped[1], np.arange(0, steps, swap_stride), False))
                for text, target, ticks, own in kinds:
                    n = len(ticks)
                    out["words"].append(np.tile(np.asarray(word_ids(text, config), np.int64), (n, 1)))
                    out["state"].append(arrays["state"][ticks].astype(np.float32))
                    out["action"].append(np.clip(arrays["action"][ticks, :POSE_DIM], -1, 1).astype(np.float32)
                                         if own else np.full((n, POSE_DIM), np.nan, np.float32))
                    out["points"].append(target_points(scene, target, arrays["object_xyz"][ticks]))
                    out["task"].append(np.full(n, config.tasks.index(meta["task"]), np.int64))
                    out["episode"].append(np.full(n, eid, np.int64))
                    if images:
                        out["image"].append(arrays[config.camera][ticks])
            eid += 1
    if eid == 0:
        raise ValueError(f"no labelled episodes in {list(map(str, folders))}")
    return [LocatorRows(**{k: np.concatenate(v) if v else None for k, v in out.items()}) for out in outs]
