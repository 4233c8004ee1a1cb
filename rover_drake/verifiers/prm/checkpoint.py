"""PRM checkpoints: finding the shipped one and the default PRM (`verifiers.factory.load_verifier("prm")`, the
last fallback of the default verifier). The folder format itself (config.json + model.safetensors, atomic writes,
no unpickling) is `rover_drake.checkpoints`, shared with the Diffusion Policy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME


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
    for folder in sorted(p for p in root.rglob(CONFIG_NAME)):
        folder = folder.parent
        if not (folder / WEIGHTS_NAME).is_file():
            continue
        try:
            cfg = json.loads((folder / CONFIG_NAME).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(cfg, dict) and {"dir_dim", "resampler_latents"} <= set(cfg):
            found.append(Path(folder))
    found.sort(key=lambda p: ("prm" not in p.name.lower(), "small" not in p.name.lower(), p.name))
    return found[0] if found else None


def default_prm(preset: str = "small", device: str | None = None, seed: int = 0) -> tuple[Any, str]:
    """The default PRM (`load_verifier("prm")`), and a sentence saying which one it is.

    The shipped checkpoint when there is one; otherwise a freshly initialised (untrained) `preset` PRM, whose
    scores carry no information: it exercises the loop and its timing, not RoVer's gains.
    """
    import torch

    from rover_drake.verifiers.prm.configuration_prm import PrmConfig
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

    folder = find_prm_checkpoint()
    if folder is not None:
        return RoVerPrm.from_pretrained(folder, device=device), f"trained PRM checkpoint {folder}"
    torch.manual_seed(seed)
    prm = RoVerPrm(PrmConfig.preset(preset), device=device)
    return prm, (f"an UNTRAINED '{preset}' PRM (no PRM checkpoint under models/checkpoints/): its scores are "
                 "random, so RoVer's choices here are uninformed")

