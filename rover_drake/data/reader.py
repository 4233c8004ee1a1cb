"""Reads episode folders back: `EpisodeDataset(root)`, one `Episode` per kept episode, and per-tick samples.

    ds = EpisodeDataset("demos/pick_place_seen")
    len(ds)                      # number of kept episodes
    ep = ds[0]                   # Episode: .meta (dict), .index, .arrays() (dict of numpy arrays, loaded on call)
    for sample in ds.iter_steps():
        sample["overhead"], sample["wrist"], sample["state"], sample["instruction"], sample["time"]
        sample["action"]         # the expert action recorded at that tick
        sample["episode"], sample["step"]

Pure numpy, no Drake. Every file is checked when it is read; a corrupt or inconsistent one raises ValueError
naming the file and what was expected.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from rover_drake.data.format import (
    ARRAY_SPECS,
    EPISODE_RE,
    FORMAT_NAME,
    OBJECT_POSE_SPECS,
    REJECTED_RE,
    check_arrays,
    check_meta,
    scene_object_count,
)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path} is missing (every episode folder holds meta.json and steps.npz)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is corrupt: not valid JSON ({exc})") from exc


@dataclass(frozen=True)
class Episode:
    """One kept episode on disk. `arrays()` loads and checks steps.npz each time it is called."""

    index: int
    path: Path
    meta: dict

    @property
    def instruction(self) -> str:
        return self.meta["instruction"]

    def __len__(self) -> int:
        return self.meta["steps"]

    def arrays(self) -> dict[str, np.ndarray]:
        npz = self.path / "steps.npz"
        if not npz.is_file():
            raise ValueError(f"{npz} is missing (every episode folder holds meta.json and steps.npz)")
        try:
            with np.load(npz, allow_pickle=False) as f:
                out = {k: f[k] for k in f.files if k in ARRAY_SPECS or k in OBJECT_POSE_SPECS}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise ValueError(f"{npz} is corrupt: cannot read it as a numpy .npz archive ({exc})") from exc
        check_arrays(out, self.meta["steps"], self.meta["image_size"], str(npz),
                     n_objects=scene_object_count(self.meta))
        return out

    def iter_steps(self) -> Iterator[dict]:
        """Per-tick samples in the observation form plus `action`, `episode` and `step`."""
        a = self.arrays()
        for t in range(len(self)):
            yield {
                "overhead": a["overhead"][t],
                "wrist": a["wrist"][t],
                "state": a["state"][t],
                "instruction": self.instruction,
                "time": float(a["time"][t]),
                "action": a["action"][t],
                "episode": self.index,
                "step": t,
            }


ON_POLICY_EXECUTORS = ("policy", "rover")  # collect's header "executor" of expert-labelled on-policy folders


class EpisodeDataset:
    """The kept episodes under `root`, in index order (rejected records and temp folders are not episodes)."""

    def __init__(self, root: str | Path, only_successful: bool = False):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"episode folder {self.root} does not exist")
        header_path = self.root / "dataset.json"
        self.header = _read_json(header_path) if header_path.exists() else {}
        if self.header and self.header.get("format") != FORMAT_NAME:
            raise ValueError(f"{header_path}: format is {self.header.get('format')!r}, expected {FORMAT_NAME!r}")
        self.episodes: list[Episode] = []
        for child in sorted(self.root.iterdir()):
            m = EPISODE_RE.match(child.name)
            if not m or not child.is_dir():
                continue
            meta = _read_json(child / "meta.json")
            check_meta(meta, str(child / "meta.json"))
            for key in ("task", "condition", "image_size"):
                if key in self.header and list(np.atleast_1d(self.header[key])) != list(np.atleast_1d(meta[key])):
                    raise ValueError(
                        f"{child / 'meta.json'}: {key} is {meta[key]!r} but {header_path} says {self.header[key]!r}"
                    )
            if only_successful and not meta["success"]:
                continue
            self.episodes.append(Episode(int(m.group(1)), child, meta))
        self.rejected = sorted(int(m.group(1)) for c in self.root.iterdir() if (m := REJECTED_RE.match(c.name)))

    @property
    def on_policy(self) -> bool:
        """True for `collect --policy-checkpoint` folders: a policy (alone, or under RoVer with `--prm-checkpoint`)
        executed, the expert labelled each state."""
        return self.header.get("executor") in ON_POLICY_EXECUTORS

    def labelled(self) -> list[Episode]:
        """The episodes whose actions a learner may take as expert labels: the successful demonstrations, or every
        episode of an on-policy folder, whose labels are the expert's at each visited state whatever the policy
        achieved (its failures are the states it most needs labels at)."""
        return list(self.episodes) if self.on_policy else [e for e in self.episodes if e.meta["success"]]

    def __len__(self) -> int:
        return len(self.episodes)

    def __getitem__(self, i: int) -> Episode:
        return self.episodes[i]

    def __iter__(self) -> Iterator[Episode]:
        return iter(self.episodes)

    @property
    def num_steps(self) -> int:
        return sum(len(e) for e in self.episodes)

    def iter_steps(self) -> Iterator[dict]:
        """Every tick of every episode, episode by episode (one episode's arrays in memory at a time)."""
        for ep in self.episodes:
            yield from ep.iter_steps()
