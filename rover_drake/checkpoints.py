"""Checkpoint folders, shared by every model of the project (PRM, Diffusion Policy): `config.json` +
`model.safetensors` (+ optimizer state for resume), written atomically and never unpickled; the JSON config
mixin, the one loader of a weights folder, and the small file helpers of the training loops. torch, no Drake."""

from __future__ import annotations

import dataclasses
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


def weights_sha256(folder: str | Path) -> str:
    """The SHA-256 of a checkpoint folder's weights file: which exact model a result or a dataset came from."""
    import hashlib

    path = Path(folder) / WEIGHTS_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{folder} has no {WEIGHTS_NAME}; expected a checkpoint folder")
    return hashlib.sha256(path.read_bytes()).hexdigest()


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


def save_training_checkpoint(folder: str | Path, model: Any, optimizer: torch.optim.Optimizer,
                             state: dict[str, Any], metadata: dict[str, str] | None = None) -> None:
    """`folder` = the model's config.json + model.safetensors + the optimizer's state + trainer_state.json (`state`),
    written atomically: what a resumable run keeps of its last finished epoch."""
    with atomic_folder(folder) as tmp:
        model.config.save(tmp / CONFIG_NAME)
        save_tensors(model.state_dict(), tmp / WEIGHTS_NAME, metadata=metadata)
        save_optimizer(optimizer, tmp)
        (tmp / TRAINER_STATE_NAME).write_text(json.dumps(state, indent=1))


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


class JsonConfig:
    """Mixin for a config dataclass saved as config.json: `to_dict`, `from_dict` (unknown fields and values of the
    wrong type raise ValueError naming the field, the value and the expected form), `save`, `load`.
    `CONFIG_LABEL` names the config in messages."""

    CONFIG_LABEL = "config"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        label = cls.CONFIG_LABEL
        if not isinstance(data, dict):
            raise ValueError(f"{label} must be a JSON object, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{label} has unknown fields {unknown}; known fields: {sorted(known)}")
        from rover_drake.fields import check_mapping

        check_mapping(cls, data, cls.__name__)  # "PrmConfig.dropout must be a number, got 'x'"
        try:
            return cls(**data)
        except TypeError as exc:
            raise ValueError(f"{label} is malformed: {exc}") from exc

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path):
        path = Path(path)
        label = cls.CONFIG_LABEL
        if not path.is_file():
            raise FileNotFoundError(f"{label} not found: {path} (expected a config.json)")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{label} {path} is not valid JSON: {exc}") from exc
        return cls.from_dict(data)


def load_weights_folder(folder: str | Path, config_cls, build, what: str):
    """The one loader of a checkpoint folder: its config (`config_cls.load`), a CPU model `build(config)`, and the
    weights checked against it (missing, unexpected, wrong-shape or non-finite tensors raise CheckpointError).
    Returns the loaded model (still on the CPU)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{what} checkpoint folder not found: {folder} "
                                f"(expected a folder with {CONFIG_NAME} and {WEIGHTS_NAME})")
    config = config_cls.load(folder / CONFIG_NAME)
    state = load_tensors(folder / WEIGHTS_NAME)
    model = build(config)
    check_state_dict(model.state_dict(), state, str(folder / WEIGHTS_NAME))
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"weights in {folder} contain NaN/inf (e.g. {bad[:3]})")
    model.load_state_dict({k: v.to(model.state_dict()[k].dtype) for k, v in state.items()})
    return model


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The whole lines of a metrics.jsonl; a line cut by an interruption ends the list."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return rows


def log_epoch(row: dict[str, Any], path: Path | None, progress: bool) -> None:
    """One training epoch's metrics: printed as key=value when `progress`, appended to metrics.jsonl at `path`."""
    if progress:
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    if path is not None:
        with open(path, "a") as f:
            f.write(json.dumps(row) + "\n")


def parse_override(text: str, what: str) -> tuple[str, Any]:
    """`--set key=value` for a config field: the value as JSON where it parses, else the string."""
    if "=" not in text:
        raise ValueError(f"--set expects key=value (a {what} field), got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value

