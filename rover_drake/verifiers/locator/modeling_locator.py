"""The locator verifier: where the named object is and where it goes, from the raw overhead frame, and the expert's
action from there; with the PRM interface (`pre_encode` / `condition` / `score`) that RoVer's systems call.

A base policy's errors at new positions are mostly horizontal, and a PRM that sees through the policy's encoders
errs with it. This verifier has its own eyes, built to extrapolate in position: a small
conv net over the frame's table crop, FiLM-conditioned on the instruction, puts out two spatial-softmax keypoints
(the object to grasp and its place; push_button's button is its own place), whose pixels become table x, y
through the camera's known pose (a ray meets the table plane), so a point outside the training region maps as
exactly as one inside. An MLP head maps the tool's state and the points' offsets (never absolute x, y) to the
expert's 6-D action `e`. At run time it reads the frame, the state and the words; it ranks candidates by their
distance to the proposals' mean steered toward e in x, y (`steering.py`).

Trained by `rover-drake train-locator` (`train_locator.py`: the locator on where the named things are at each tick,
privileged, the head on the expert's labels; training seeds only). Shapes: B frames; image [B, 3, S, S]
float in [0, 1]; words [B, L] int64 (0 pads); state [B, 8]; points [B, 2, 2] table x, y.
"""

from __future__ import annotations

import zlib
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME, atomic_folder, load_weights_folder, save_tensors
from rover_drake.interfaces import OBS_INSTRUCTION, OBS_STATE, POSE_DIM, STATE_DIM
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.steering import steered_target, target_scores
from rover_drake.verifiers.reference import proposal_mean

POINTS = ("object", "place")  # the keypoints, in order


def word_ids(instruction: str, config: LocatorConfig) -> list[int]:
    """The instruction's words as hash buckets 1..word_buckets-1, in order (two colours trade roles by word order),
    padded with 0 to max_words. With `config.colour_grounding` on, a colour word of the table (`colour_table`)
    is word_buckets + its index there instead, so that the locator can embed it from its RGB."""
    if not isinstance(instruction, str):
        raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
    words = instruction.lower().replace(",", " ").replace(".", " ").split()[: config.max_words]
    colours = colour_table()[1] if config.colour_grounding != "off" else {}
    ids = [config.word_buckets + colours[w] if w in colours else word_bucket(w, config) for w in words]
    return ids + [0] * (config.max_words - len(ids))


def word_bucket(word: str, config: LocatorConfig) -> int:
    return 1 + zlib.crc32(word.encode()) % (config.word_buckets - 1)


@lru_cache(maxsize=1)
def colour_table() -> tuple[np.ndarray, dict[str, int]]:
    """matplotlib's CSS4 colour names: ([C, 3] RGB in [0, 1], name -> row), sorted by name (a fixed table)."""
    from matplotlib.colors import CSS4_COLORS, to_rgb

    names = sorted(CSS4_COLORS)
    return np.array([to_rgb(CSS4_COLORS[n]) for n in names]), {n: i for i, n in enumerate(names)}


class TablePlane:
    """The camera's pixels to and from table x, y on the plane z = plane_z (a pinhole, no distortion)."""

    def __init__(self, config: LocatorConfig) -> None:
        if not config.camera_rotation or config.focal <= 0:
            raise ValueError("the locator config has no camera geometry; build it with LocatorConfig.from_scenario()")
        self.rot = np.asarray(config.camera_rotation, dtype=np.float64)
        self.pos = np.asarray(config.camera_position, dtype=np.float64)
        self.focal, self.centre = float(config.focal), np.asarray(config.principal_point, dtype=np.float64)
        self.z = float(config.plane_z)

    def pixel_of(self, xy) -> np.ndarray:
        """[..., 2] table x, y -> [..., 2] pixel (column, row)."""
        xy = np.asarray(xy, dtype=np.float64)
        pw = np.concatenate([xy, np.full(xy.shape[:-1] + (1,), self.z)], -1) - self.pos
        pc = pw @ self.rot  # camera coordinates: R^T (p - position)
        return self.focal * pc[..., :2] / pc[..., 2:] + self.centre

    def table_of(self, uv: torch.Tensor) -> torch.Tensor:
        """[..., 2] pixel (column, row) -> [..., 2] table x, y (differentiable)."""
        rot = torch.as_tensor(self.rot, dtype=uv.dtype, device=uv.device)
        centre = torch.as_tensor(self.centre, dtype=uv.dtype, device=uv.device)
        ray = torch.cat([(uv - centre) / self.focal, torch.ones_like(uv[..., :1])], -1) @ rot.T
        s = (self.z - float(self.pos[2])) / ray[..., 2:]
        return torch.as_tensor(self.pos[:2], dtype=uv.dtype, device=uv.device) + s * ray[..., :2]


def _conv(i: int, o: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(i, o, 3, stride, 1), nn.GroupNorm(8, o), nn.ReLU())


class Locator(nn.Module):
    """[B, 3, S, S], [B, L] -> ([B, 2, 2] table x, y of the two points, [B, 2, h*w] log-attention over the feature
    grid of the crop, at half its resolution)."""

    def __init__(self, config: LocatorConfig) -> None:
        super().__init__()
        self.crop, self.plane = tuple(config.crop), TablePlane(config)
        w = config.width
        self.emb = nn.Embedding(config.word_buckets, config.word_dim, padding_idx=0)
        self.word_buckets, self.grounding = config.word_buckets, config.colour_grounding
        self.colour_map = None
        if self.grounding != "off":
            rgb, names = colour_table()
            self.register_buffer("colour_rgb", torch.tensor(rgb, dtype=torch.float32), persistent=False)
            self.register_buffer("colour_bucket", torch.tensor([word_bucket(n, config) for n in names]),
                                 persistent=False)
            # orthogonal: RGB distances are kept at the start, so unseen colours begin beside their neighbours
            self.colour_map = nn.Linear(3, config.word_dim)
            nn.init.orthogonal_(self.colour_map.weight, gain=3.0)
            nn.init.zeros_(self.colour_map.bias)
        self.gru = nn.GRU(config.word_dim, config.text_width, batch_first=True)
        self.c1, self.c2, self.c3 = _conv(5, 16, 1), _conv(16, w, 2), _conv(w, w, 1)  # rgb + 2 coordinate channels
        self.film = nn.Linear(config.text_width, 2 * w)
        self.c4, self.c5 = _conv(w, w, 1), _conv(w, w, 1)
        self.kp = nn.Conv2d(w, len(POINTS), 1)
        r0, r1, c0, c1 = self.crop
        rows = torch.arange(r0, r1, 2, dtype=torch.float32) + 0.5
        cols = torch.arange(c0, c1, 2, dtype=torch.float32) + 0.5
        gv, gu = torch.meshgrid(rows, cols, indexing="ij")  # each feature cell's centre in frame pixels
        self.register_buffer("grid", torch.stack([gu.reshape(-1), gv.reshape(-1)], -1), persistent=False)
        v, u = torch.meshgrid(torch.linspace(-1, 1, r1 - r0), torch.linspace(-1, 1, c1 - c0), indexing="ij")
        self.register_buffer("coords", torch.stack([u, v])[None], persistent=False)  # [1, 2, h, w], built once

    def embed_words(self, words: torch.Tensor) -> torch.Tensor:
        """[B, L] word ids -> [B, L, word_dim]; colour ids (>= word_buckets, colour grounding on) from their RGB."""
        if self.colour_map is None:
            return self.emb(words)
        colour = words >= self.word_buckets
        ci = (words - self.word_buckets).clamp(min=0)
        e = self.emb(torch.where(colour, self.colour_bucket[ci], words))
        c = self.colour_map(self.colour_rgb[ci] - 0.5).to(e.dtype)
        return torch.where(colour[..., None], c + e if self.grounding == "add" else c, e)

    def text(self, words: torch.Tensor) -> torch.Tensor:
        lengths = (words > 0).sum(1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(self.embed_words(words), lengths, batch_first=True,
                                                   enforce_sorted=False)
        return self.gru(packed)[1][0]  # [B, text_width]

    def forward(self, image: torch.Tensor, words: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pts, logatt, _ = self.features(image, words)
        return pts, logatt

    def features(self, image: torch.Tensor, words: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`forward`'s points [B, 2, 2] and log-attention [B, 2, hw], and the last feature map [B, width, hw]
        that the keypoints read."""
        r0, r1, c0, c1 = self.crop
        x = image[:, :, r0:r1, c0:c1]
        x = torch.cat([x, self.coords.expand(x.shape[0], -1, -1, -1)], 1)
        x = self.c3(self.c2(self.c1(x)))
        g, beta = self.film(self.text(words)).chunk(2, 1)
        x = self.c5(self.c4(x * (1 + g[:, :, None, None]) + beta[:, :, None, None]))
        logatt = torch.log_softmax(self.kp(x).flatten(2), -1)  # [B, 2, hw]
        return self.plane.table_of(logatt.exp() @ self.grid), logatt, x.flatten(2)

    def heatmap_loss(self, logatt: torch.Tensor, xy: torch.Tensor, sigma: float = 1.5) -> torch.Tensor:
        """[B, 2] cross-entropy of each point's attention against a Gaussian (sigma in feature cells) at the
        labelled point's pixel; xy [B, 2, 2] table x, y."""
        uv = torch.as_tensor(self.plane.pixel_of(xy.detach().cpu().numpy()), dtype=logatt.dtype, device=logatt.device)
        d2 = ((self.grid[None, None] - uv[:, :, None]) ** 2).sum(-1) / (2 * sigma) ** 2
        return -(torch.softmax(-0.5 * d2, -1) * logatt).sum(-1)


def head_inputs(state: torch.Tensor, points: torch.Tensor, task_idx: torch.Tensor, n_tasks: int) -> torch.Tensor:
    """[B, 8], [B, 2, 2], [B] -> [B, 12 + n_tasks]: the state without its x, y, the task one-hot, each point's
    offset from the tool and the place's from the object (x10: decimetres). No absolute x, y: the expert's law
    depends on offsets, and absolute positions outside the training region cannot be extrapolated to."""
    rel = (points - state[:, None, :2]).flatten(1) * 10.0
    return torch.cat([state[:, 2:], F.one_hot(task_idx, n_tasks).to(state.dtype), rel,
                      (points[:, 1] - points[:, 0]) * 10.0], 1)


class LocatorHead(nn.Module):
    """The expert's 6-D pose action [B, 6] from the state and the two points."""

    def __init__(self, config: LocatorConfig) -> None:
        super().__init__()
        self.n_tasks, w = len(config.tasks), config.head_width
        self.net = nn.Sequential(nn.Linear(12 + self.n_tasks, w), nn.ReLU(), nn.Linear(w, w), nn.ReLU(),
                                 nn.Linear(w, w), nn.ReLU(), nn.Linear(w, POSE_DIM))

    def forward(self, state: torch.Tensor, points: torch.Tensor, task_idx: torch.Tensor) -> torch.Tensor:
        return self.net(head_inputs(state, points, task_idx, self.n_tasks))


class LocatorVerifier(nn.Module):
    """The locator and its head, loaded from and saved to a checkpoint folder. `for_task(name)` gives the scorer
    RoVer calls (`LocatorScorer`); the head is conditioned on the task as well as the words."""

    def __init__(self, config: LocatorConfig) -> None:
        super().__init__()
        self.config = config
        self.loc, self.head = Locator(config), LocatorHead(config)

    @torch.no_grad()
    def estimate(self, image_uint8: np.ndarray, instructions: list[str], state: np.ndarray,
                 task_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[B, S, S, 3] uint8 frames, B words, [B, 8] states, [B] task indices -> ([B, 2, 2] located points, [B, 6]
        the expert-action estimate)."""
        img = np.asarray(image_uint8)
        s = self.config.image_size
        if img.ndim != 4 or img.shape[1:] != (s, s, 3) or img.dtype != np.uint8:
            raise ValueError(f"the locator needs {self.config.camera} frames as uint8 [B, {s}, {s}, 3], got "
                             f"{img.dtype} {img.shape}")
        if len(instructions) != len(img):
            raise ValueError(f"one instruction per frame: got {len(instructions)} for {len(img)} frames")
        state = np.asarray(state, dtype=np.float32)
        if state.shape != (len(img), STATE_DIM):
            raise ValueError(f"state must be [B, {STATE_DIM}] with B = {len(img)}, got {state.shape}")
        device = self.loc.grid.device
        image = torch.from_numpy(np.ascontiguousarray(img)).to(device).permute(0, 3, 1, 2).float() / 255.0
        words = torch.tensor([word_ids(t, self.config) for t in instructions], device=device)
        pts = self.loc(image, words)[0]
        e = self.head(torch.from_numpy(state).to(device), pts, torch.as_tensor(task_idx, device=device))
        return pts.cpu().numpy().astype(np.float64), e.cpu().numpy().astype(np.float64)

    def task_index(self, task: str) -> int:
        if task not in self.config.tasks:
            raise ValueError(f"this locator verifier knows the tasks {self.config.tasks}; got {task!r}")
        return self.config.tasks.index(task)

    def for_task(self, task: str) -> "LocatorScorer":
        return LocatorScorer(self, task)

    @classmethod
    def from_pretrained(cls, folder: str | Path, device: str | torch.device | None = None) -> "LocatorVerifier":
        model = load_weights_folder(folder, LocatorConfig, cls, "locator verifier")
        return model.to(device if device is not None else "cpu").eval()

    def save_pretrained(self, folder: str | Path) -> None:
        with atomic_folder(folder) as tmp:
            self.config.save(Path(tmp) / CONFIG_NAME)
            save_tensors(self.state_dict(), Path(tmp) / WEIGHTS_NAME)


class LocatorCache(NamedTuple):
    """One tick's cache: the expert-action estimate [6], and the target pose [6] once conditioned on the tick's
    proposals (None before)."""

    estimate: np.ndarray
    target: np.ndarray | None = None


class LocatorScorer:
    """The PRM interface over a LocatorVerifier for one task: `pre_encode(obs)` locates and estimates once per tick,
    `condition(cache, proposals)` steers the proposals' mean toward the estimate (`steered_target`), and
    `score(cache, actions)` ranks by the distance to that target, with directions toward it (for mode "dg")."""

    def __init__(self, verifier: LocatorVerifier, task: str) -> None:
        self.verifier, self.task = verifier, task
        self.task_idx = verifier.task_index(task)
        self.config = verifier.config  # sigma_base: the expansion scale (rollout.settings.tts_config)

    def set_dtype(self, dtype) -> None:
        if dtype not in (None, "auto", "fp32", torch.float32):
            raise ValueError(f"the locator verifier scores in fp32 only (it is small); got dtype {dtype!r}")

    def pre_encode(self, obs: dict) -> LocatorCache:
        """The tick's expert-action estimate, clipped to the action range; FloatingPointError where it is not
        finite."""
        cam = self.config.camera
        for key in (cam, OBS_STATE, OBS_INSTRUCTION):
            if key not in obs:
                raise ValueError(f"the locator verifier needs obs[{key!r}]; got keys {sorted(obs)}")
        _, e = self.verifier.estimate(np.asarray(obs[cam])[None], [obs[OBS_INSTRUCTION]],
                                      np.asarray(obs[OBS_STATE], dtype=np.float32)[None], np.array([self.task_idx]))
        if not np.all(np.isfinite(e)):  # a refusal: the selector falls back and counts it (prm_refused)
            raise FloatingPointError(f"the locator verifier's estimate is not finite: {e[0]}")
        return LocatorCache(np.clip(e[0], -1.0, 1.0))

    def condition(self, cache: LocatorCache, proposals: np.ndarray) -> LocatorCache:
        """The cache with this tick's target, from its proposals [N, 7] (a new cache; the given one is kept)."""
        c = self.config
        target = steered_target(proposal_mean(proposals), cache.estimate, c.gain, c.agree_cos, c.min_move)[0]
        return cache._replace(target=target)

    def score(self, cache: LocatorCache, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(cache, LocatorCache) or cache.target is None:
            raise ValueError("the locator scores against the tick's target: call condition(cache, proposals) "
                             "before score, as rover_select does")
        return target_scores(cache.target, actions)
