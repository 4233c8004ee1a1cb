"""`LocatorConfig`: the sizes, the camera geometry and the test-time rule of the locator verifier, saved as
config.json (`kind: "locator"` tells it from a PRM's)."""

from __future__ import annotations

from dataclasses import dataclass, field

from rover_drake.checkpoints import JsonConfig

LOCATOR_KIND = "locator"
COLOUR_GROUNDINGS = ("off", "add", "replace")  # LocatorConfig.colour_grounding


@dataclass
class LocatorConfig(JsonConfig):
    """The locator verifier (`modeling_locator.py`). Its image geometry is the packaged scenario's overhead camera,
    copied in (`from_scenario`) so that a checkpoint maps pixels to the table as it was trained to."""

    CONFIG_LABEL = "locator config"

    kind: str = LOCATOR_KIND
    tasks: list[str] = field(default_factory=lambda: ["pick_place", "stack_bowls", "push_button"])
    # --- perception: the overhead frame's table crop, a conv net FiLM-conditioned on the words ---
    camera: str = "overhead"
    image_size: int = 128
    crop: list[int] = field(default_factory=lambda: [40, 104, 16, 96])  # rows r0, r1, columns c0, c1 (pixels)
    width: int = 32
    word_buckets: int = 512  # words hash (CRC-32) into buckets 1..word_buckets-1; 0 pads
    max_words: int = 16
    word_dim: int = 32
    text_width: int = 64
    # colour words (matplotlib's CSS4 table) embedded from their RGB through a learned linear map, so that a colour
    # never trained on means the pixels it names: "off" (hash buckets only), "add" (map + the word's bucket),
    # "replace" (the map alone for colour words)
    colour_grounding: str = "off"
    # --- pixels to the table: a pixel's ray meets the plane z = plane_z ---
    plane_z: float = 0.76
    camera_rotation: list[list[float]] = field(default_factory=list)  # world-from-camera R (3 x 3)
    camera_position: list[float] = field(default_factory=list)  # world (3)
    focal: float = 0.0  # pixels
    principal_point: list[float] = field(default_factory=list)  # (column, row) pixels
    # --- the head: the expert's 6-D action from the state and the two points' offsets ---
    head_width: int = 256
    # --- the test-time rule (`steering.py`); tune it on validation seeds ---
    gain: float = 1.0
    agree_cos: float | None = 0.7
    min_move: float = 0.2
    sigma_base: float = 0.1  # the expansion scale RoVer uses with it (the PRM's, as the screens ran)

    def __post_init__(self) -> None:
        from rover_drake.fields import check_fields

        check_fields(self)  # types first: "LocatorConfig.gain must be a number, got 'x'"
        if self.kind != LOCATOR_KIND:
            raise ValueError(f"locator config kind must be {LOCATOR_KIND!r}, got {self.kind!r}")
        if self.colour_grounding not in COLOUR_GROUNDINGS:
            raise ValueError(f"LocatorConfig.colour_grounding must be one of {COLOUR_GROUNDINGS}, got "
                             f"{self.colour_grounding!r}")
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must be a non-empty list of distinct task names, got {self.tasks!r}")
        r0, r1, c0, c1 = self.crop
        if not (0 <= r0 < r1 <= self.image_size and 0 <= c0 < c1 <= self.image_size) or (r1 - r0) % 2 or (c1 - c0) % 2:
            raise ValueError(f"crop [r0, r1, c0, c1] must lie inside the {self.image_size}-px frame with even sides, "
                             f"got {self.crop}")
        if self.camera_rotation and (len(self.camera_rotation) != 3 or any(len(r) != 3 for r in self.camera_rotation)):
            raise ValueError("camera_rotation must be a 3 x 3 list")

    @classmethod
    def from_scenario(cls, **overrides) -> "LocatorConfig":
        """The defaults with the camera geometry of the packaged scenario's camera (`overrides` may name it)."""
        import numpy as np

        from rover_drake.station.scenario import load_scenario

        name = overrides.get("camera", cls.camera)
        cam = load_scenario().cameras[name]
        if cam.width != cam.height:
            raise ValueError(f"the locator needs a square frame; camera {name!r} is {cam.width}x{cam.height}")
        X = cam.X_PB.GetDeterministicValue()  # the camera's base frame is the world
        geometry = dict(image_size=int(cam.width), camera_rotation=np.asarray(X.rotation().matrix()).tolist(),
                        camera_position=np.asarray(X.translation()).tolist(), focal=float(cam.focal_x()),
                        principal_point=[float(v) for v in cam.principal_point()])
        return cls(**{**geometry, **overrides})
