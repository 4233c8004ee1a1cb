"""Checkpoint folders: `config.json` + `model.safetensors` (+ optimizer state for resume), never unpickled."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
OPTIMIZER_NAME = "optimizer.safetensors"
OPTIMIZER_META_NAME = "optimizer.json"
TRAINER_STATE_NAME = "trainer_state.json"


class CheckpointError(ValueError):
    """A checkpoint folder is missing a file, corrupt, or does not match the model's config."""


def save_tensors(tensors: dict[str, torch.Tensor], path: str | Path, metadata: dict[str, str] | None = None) -> None:
    from safetensors.torch import save_file

    # safetensors wants contiguous, unshared CPU tensors.
    flat = {k: v.detach().to("cpu").contiguous().clone() for k, v in tensors.items()}
    save_file(flat, str(path), metadata=metadata)


def load_tensors(path: str | Path) -> dict[str, torch.Tensor]:
    """Read a safetensors file; a missing or corrupt file raises a clear error."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors raises SafetensorError / OSError on truncated or garbled files
        raise CheckpointError(f"checkpoint file {path} is corrupt or not a safetensors file: {exc}") from exc


def check_state_dict(expected: dict[str, torch.Tensor], found: dict[str, torch.Tensor], source: str) -> None:
    """Raise CheckpointError listing missing / unexpected / wrong-shape tensors."""
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    bad = sorted(
        f"{k}: checkpoint {tuple(found[k].shape)} vs config {tuple(expected[k].shape)}"
        for k in set(expected) & set(found)
        if tuple(expected[k].shape) != tuple(found[k].shape)
    )
    if missing or unexpected or bad:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing (e.g. {missing[:3]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[:3]})")
        if bad:
            parts.append(f"{len(bad)} with wrong shapes (e.g. {bad[:3]})")
        raise CheckpointError(f"weights in {source} do not match config.json: " + "; ".join(parts))


def atomic_folder(final: str | Path):
    """Context manager: write into a temporary sibling folder, then rename it over `final`."""
    return _AtomicFolder(Path(final))


class _AtomicFolder:
    def __init__(self, final: Path):
        self.final = final

    def __enter__(self) -> Path:
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.tmp", dir=self.final.parent))
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        old = None
        if self.final.exists():
            old = self.final.with_name(f".{self.final.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(self.final, old)
        os.replace(self.tmp, self.final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def save_optimizer(optimizer: torch.optim.Optimizer, folder: str | Path) -> None:
    """Optimizer state as safetensors (tensors) + json (hyperparameters and scalar entries)."""
    state = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for pid, entry in state["state"].items():
        for key, value in entry.items():
            name = f"{pid}.{key}"
            if torch.is_tensor(value):
                tensors[name] = value
            else:
                scalars[name] = value
    save_tensors(tensors, Path(folder) / OPTIMIZER_NAME)
    meta = {"param_groups": state["param_groups"], "scalars": scalars, "param_ids": sorted(state["state"])}
    (Path(folder) / OPTIMIZER_META_NAME).write_text(json.dumps(meta))


def load_optimizer(optimizer: torch.optim.Optimizer, folder: str | Path) -> None:
    folder = Path(folder)
    meta_path = folder / OPTIMIZER_META_NAME
    if not meta_path.is_file():
        raise FileNotFoundError(f"optimizer state not found: {meta_path}")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"optimizer state {meta_path} is not valid JSON: {exc}") from exc
    tensors = load_tensors(folder / OPTIMIZER_NAME)
    state: dict[int, dict[str, Any]] = {int(pid): {} for pid in meta["param_ids"]}
    for name, value in tensors.items():
        pid, key = name.split(".", 1)
        state[int(pid)][key] = value
    for name, value in meta["scalars"].items():
        pid, key = name.split(".", 1)
        state[int(pid)][key] = value
    try:
        optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    except (ValueError, KeyError, RuntimeError) as exc:
        raise CheckpointError(f"optimizer state in {folder} does not match the model: {exc}") from exc


def find_prm_checkpoint() -> Path | None:
    """The shipped PRM checkpoint folder under models/checkpoints/, if any.

    A checkpoint is a folder with config.json + model.safetensors whose config is a PrmConfig (it has the
    `dir_dim` and `resampler_latents` fields). Among several, names containing "prm" come first, then "small",
    then by name.
    """
    from rover_drake.paths import checkpoints_dir

    try:
        root = checkpoints_dir()
    except FileNotFoundError:
        return None
    if not root.is_dir():
        return None
    found = []
    for folder in sorted(p for p in root.rglob("config.json")):
        folder = folder.parent
        if not (folder / "model.safetensors").is_file():
            continue
        try:
            cfg = json.loads((folder / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if isinstance(cfg, dict) and {"dir_dim", "resampler_latents"} <= set(cfg):
            found.append(Path(folder))
    found.sort(key=lambda p: ("prm" not in p.name.lower(), "small" not in p.name.lower(), p.name))
    return found[0] if found else None


def default_prm(preset: str = "small", device: str | None = None, seed: int = 0) -> tuple[Any, str]:
    """The PRM to use out of the box, and a sentence saying which one it is.

    The shipped checkpoint when there is one; otherwise a freshly initialised (untrained) `preset` PRM, whose
    scores carry no information: it exercises the loop and its timing, not RoVer's gains.
    """
    from rover_drake.prm.configuration_prm import PrmConfig
    from rover_drake.prm.modeling_prm import RoVerPrm

    folder = find_prm_checkpoint()
    if folder is not None:
        return RoVerPrm.from_pretrained(folder, device=device), f"trained PRM checkpoint {folder}"
    torch.manual_seed(seed)
    prm = RoVerPrm(PrmConfig.preset(preset), device=device)
    return prm, (f"an UNTRAINED '{preset}' PRM (no PRM checkpoint under models/checkpoints/): its scores are "
                 "random, so RoVer's choices here are uninformed")
