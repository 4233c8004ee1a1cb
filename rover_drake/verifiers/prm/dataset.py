"""Per-tick training samples for the PRM: (observation, expert action), from demonstrations or synthetic.

`PrmSteps` keeps the subsampled ticks in memory as arrays (images stay uint8). Demonstrations come from
`rover_drake.data.EpisodeDataset` (the `collect` output, docs/interfaces.md); `synthetic_steps` builds a problem
whose answer is known (the expert action is a fixed function of the state, drawn into the images too), for tests
and for `train-prm --synthetic`.

A base policy's proposals recorded at the ticks of a demonstration folder (`rover-drake prm-proposals`, for the
policy-proposal tuples of `policy_tuples.py`) live in a folder of their own: `proposals.json` names the
demonstration folder, the policy and N, and `<episode folder name>.npz` holds `proposals` [T, N, 7] per episode.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

PROPOSALS_META = "proposals.json"


def proposals_file(folder: str | Path, episode_path: str | Path) -> Path:
    """Where the proposals recorded at one episode's ticks live in a proposals folder."""
    return Path(folder) / f"{Path(episode_path).name}.npz"


@dataclass
class PrmSteps:
    """Ticks in observation form: images [N, S, S, 3] uint8, state [N, 8], expert action [N, 7]."""

    overhead: np.ndarray
    wrist: np.ndarray
    state: np.ndarray
    action: np.ndarray
    instruction_ids: np.ndarray  # [N] index into `instructions`
    instructions: list[str]
    episode: np.ndarray  # [N] episode index (for splitting by episode)
    task: np.ndarray | None = None  # [N] task name per tick (per-task metrics); None: one unnamed task
    proposals: np.ndarray | None = None  # [N, P, 7] a base policy's proposals per tick, NaN rows where none

    def __post_init__(self) -> None:
        n = len(self.state)
        if self.task is None:
            self.task = np.full(n, "", dtype=object)
        self.task = np.asarray(self.task, dtype=object)
        for name in ("overhead", "wrist", "action", "instruction_ids", "episode", "task"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"PrmSteps.{name} has {len(getattr(self, name))} rows, state has {n}")
        if n and (self.overhead.dtype != np.uint8 or self.overhead.ndim != 4 or self.overhead.shape[-1] != 3):
            raise ValueError(f"overhead images must be uint8 [N, S, S, 3], got {self.overhead.dtype} "
                             f"{self.overhead.shape}")
        if self.state.ndim != 2 or self.state.shape[1:] != (8,) or self.action.shape[1:] != (7,):
            raise ValueError(f"state must be [N, 8] and action [N, 7], got {self.state.shape}, {self.action.shape}")
        if not (np.isfinite(self.state).all() and np.isfinite(self.action).all()):
            raise ValueError("training data contains NaN/inf states or actions")
        if self.proposals is not None:
            p = self.proposals
            if p.ndim != 3 or p.shape[0] != n or p.shape[2] != 7 or p.shape[1] < 1:
                raise ValueError(f"PrmSteps.proposals must be [N={n}, P, 7], got {p.shape}")

    def __len__(self) -> int:
        return len(self.state)

    @property
    def image_size(self) -> int:
        return int(self.overhead.shape[1])

    def batch(self, idx: np.ndarray) -> tuple[dict, np.ndarray]:
        """Observation batch (the batched form of docs/interfaces.md) and expert actions [B, 7]."""
        obs = {
            "overhead": self.overhead[idx],
            "wrist": self.wrist[idx],
            "state": self.state[idx].astype(np.float32),
            "instruction": [self.instructions[i] for i in self.instruction_ids[idx]],
        }
        return obs, self.action[idx].astype(np.float32)

    @property
    def has_proposals(self) -> np.ndarray:
        """[N] bool: the ticks that carry recorded policy proposals."""
        if self.proposals is None:
            return np.zeros(len(self), dtype=bool)
        return np.isfinite(self.proposals).all(axis=(1, 2))

    def subset(self, idx: np.ndarray) -> "PrmSteps":
        return PrmSteps(self.overhead[idx], self.wrist[idx], self.state[idx], self.action[idx],
                        self.instruction_ids[idx], self.instructions, self.episode[idx], self.task[idx],
                        None if self.proposals is None else self.proposals[idx])

    def by_task(self) -> dict[str, "PrmSteps"]:
        """One subset per task name, sorted by name."""
        return {str(t): self.subset(np.flatnonzero(self.task == t)) for t in sorted(set(self.task.tolist()))}

    def split_by_episode(self, val_fraction: float, seed: int = 0) -> tuple["PrmSteps", "PrmSteps"]:
        """Hold out whole episodes for validation (at least one when there are two or more)."""
        if not 0.0 < val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
        eps = np.unique(self.episode)
        if len(eps) < 2:
            raise ValueError(f"need at least 2 episodes to split train/validation, found {len(eps)}")
        rng = np.random.default_rng(seed)
        n_val = min(max(1, int(round(val_fraction * len(eps)))), len(eps) - 1)
        val_eps = rng.choice(eps, size=n_val, replace=False)
        is_val = np.isin(self.episode, val_eps)
        return self.subset(np.flatnonzero(~is_val)), self.subset(np.flatnonzero(is_val))


def read_proposals_folders(folders: Sequence[str | Path], roots: Sequence[str | Path]) -> dict[Path, tuple[Path, int]]:
    """Map each demonstration folder (resolved) to the proposals folder recorded on it and its N, checking that
    every proposals folder names one of `roots` and that all have the same N."""
    known = {Path(r).resolve() for r in roots}
    out: dict[Path, tuple[Path, int]] = {}
    for folder in map(Path, folders):
        try:
            meta = json.loads((folder / PROPOSALS_META).read_text())
            data, n = Path(meta["data"]).resolve(), int(meta["N"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{folder} is not a proposals folder: {folder / PROPOSALS_META} is missing or "
                             f"corrupt ({exc}); make one with `rover-drake prm-proposals`") from exc
        if data not in known:
            raise ValueError(f"proposals folder {folder} was recorded on {data}, which is not among the "
                             f"demonstration folders {sorted(map(str, known))}")
        if data in out:
            raise ValueError(f"two proposals folders for {data}: {out[data][0]} and {folder}")
        out[data] = (folder, n)
    if len({n for _, n in out.values()}) > 1:
        raise ValueError(f"proposals folders record different N: {sorted({n for _, n in out.values()})}")
    return out


def _episode_proposals(folder: Path, ep, n: int) -> np.ndarray:
    path = proposals_file(folder, ep.path)
    try:
        with np.load(path, allow_pickle=False) as f:
            p = f["proposals"]
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ValueError(f"{path} is missing or corrupt ({exc}); rerun `rover-drake prm-proposals` (it resumes)") \
            from exc
    if p.shape != (len(ep), n, 7) or not np.isfinite(p).all():
        raise ValueError(f"{path} must hold finite proposals of shape {(len(ep), n, 7)}, got {p.shape}")
    return p.astype(np.float32)


def load_demonstrations(root: str | Path | Sequence[str | Path], subsample: float = 0.2, seed: int = 0,
                        image_size: int | None = None, only_successful: bool = True,
                        proposals: Sequence[str | Path] = ()) -> PrmSteps:
    """Read `collect`'s episode folders (one or several, e.g. one per task) and keep a random `subsample`
    fraction of the ticks (the paper: 20%). Episodes are numbered across folders, so splits stay by episode.
    `only_successful` keeps the labelled episodes (`EpisodeDataset.labelled`: on-policy folders keep all).

    `proposals`: folders of recorded policy proposals (`rover-drake prm-proposals`), each on one of the
    demonstration folders; their ticks get `PrmSteps.proposals`, the other folders' ticks NaN rows."""
    from rover_drake.data.reader import EpisodeDataset

    if not 0.0 < subsample <= 1.0:
        raise ValueError(f"subsample must be in (0, 1], got {subsample}")
    roots = [root] if isinstance(root, (str, Path)) else list(root)
    recorded = read_proposals_folders(proposals, roots)
    n_prop = next(iter(recorded.values()))[1] if recorded else 0
    datasets = [(EpisodeDataset(r), recorded.get(Path(r).resolve())) for r in roots]
    episodes = [(ep, rec) for ds, rec in datasets for ep in (ds.labelled() if only_successful else ds)]
    if not episodes:
        raise ValueError(f"no {'labelled ' if only_successful else ''}episodes found in "
                         f"{', '.join(map(str, roots))}")
    rng = np.random.default_rng(seed)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("overhead", "wrist", "state", "action", "ins", "ep", "task",
                                                          "prop")}
    instructions: list[str] = []
    for number, (ep, rec) in enumerate(episodes):
        arrays = ep.arrays()
        t = len(ep)
        keep = np.flatnonzero(rng.random(t) < subsample)
        if len(keep) == 0:
            keep = rng.integers(0, t, size=1)
        if recorded:
            parts["prop"].append(_episode_proposals(rec[0], ep, n_prop)[keep] if rec is not None
                                 else np.full((len(keep), n_prop, 7), np.nan, dtype=np.float32))
        if image_size is not None and tuple(arrays["overhead"].shape[1:3]) != (image_size, image_size):
            raise ValueError(f"episode {ep.path} has {arrays['overhead'].shape[1:3]} images but the PRM config "
                             f"expects image_size={image_size}; record with that size or change the config")
        if ep.instruction not in instructions:
            instructions.append(ep.instruction)
        for key in ("overhead", "wrist", "state", "action"):
            parts[key].append(arrays[key][keep])
        parts["ins"].append(np.full(len(keep), instructions.index(ep.instruction)))
        parts["ep"].append(np.full(len(keep), number))
        parts["task"].append(np.full(len(keep), str(ep.meta.get("task", "")), dtype=object))
    return PrmSteps(*(np.concatenate(parts[k]) for k in ("overhead", "wrist", "state", "action", "ins")),
                    instructions, np.concatenate(parts["ep"]), np.concatenate(parts["task"]),
                    np.concatenate(parts["prop"]) if recorded else None)


SYNTHETIC_INSTRUCTIONS = ("move to the red target", "reach the goal", "approach the marker")


def synthetic_expert(state: np.ndarray, seed: int = 1234) -> np.ndarray:
    """The known answer: a_e^pose = 0.5 tanh(A s + c) (A, c fixed by `seed`), gripper closes when x > 0."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((6, 8)) / np.sqrt(8.0)
    c = 0.3 * rng.standard_normal(6)
    pose = 0.5 * np.tanh(state @ a.T + c)
    grip = np.where(state[:, :1] > 0, 1.0, -1.0)
    return np.concatenate([pose, grip], axis=1).astype(np.float32)


def synthetic_steps(n: int, image_size: int = 128, seed: int = 0, episode_length: int = 20) -> PrmSteps:
    """A problem with a known answer: random states, images that draw the end effector (overhead: a square at
    (x, y); wrist: brightness from z), and the expert action `synthetic_expert(state)`."""
    if n < 1:
        raise ValueError(f"synthetic dataset needs n >= 1, got {n}")
    rng = np.random.default_rng(seed)
    pose = rng.uniform(-1.0, 1.0, size=(n, 6))
    closed = rng.random(n) < 0.5
    state = np.concatenate([pose, np.stack([~closed, closed], 1).astype(float)], axis=1).astype(np.float32)
    s = image_size
    overhead = np.full((n, s, s, 3), 40, dtype=np.uint8)
    half = max(1, s // 16)
    cx = ((pose[:, 0] + 1) / 2 * (s - 1)).astype(int)
    cy = ((pose[:, 1] + 1) / 2 * (s - 1)).astype(int)
    for i in range(n):
        overhead[i, max(cy[i] - half, 0):cy[i] + half + 1, max(cx[i] - half, 0):cx[i] + half + 1] = (220, 40, 40)
    level = ((pose[:, 2] + 1) / 2 * 200 + 20).astype(np.uint8)
    wrist = np.broadcast_to(level[:, None, None, None], (n, s, s, 3)).copy()
    wrist[:, :, :, 1] = 255 - wrist[:, :, :, 1]
    ins = rng.integers(0, len(SYNTHETIC_INSTRUCTIONS), size=n)
    return PrmSteps(overhead, wrist, state, synthetic_expert(state), ins, list(SYNTHETIC_INSTRUCTIONS),
                    np.arange(n) // episode_length)
