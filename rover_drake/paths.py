"""Where the repo's own assets live. Nothing is downloaded: models come from models/ in this repo."""

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def models_dir() -> Path:
    """The folder holding package.xml, the robot, the scene assets and checkpoints.

    ROVER_DRAKE_MODELS overrides it (for a non-editable install that keeps models/ elsewhere).
    """
    path = Path(os.environ.get("ROVER_DRAKE_MODELS", REPO_ROOT / "models"))
    if not (path / "package.xml").is_file():
        raise FileNotFoundError(
            f"rover-drake models folder not found at {path} (expected a package.xml there); "
            "install the repo with `pip install -e .` or set ROVER_DRAKE_MODELS"
        )
    return path


def checkpoints_dir() -> Path:
    return models_dir() / "checkpoints"
