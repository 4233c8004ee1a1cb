"""The scene objects the tasks draw from, and which of them each condition may use. Pure Python, no Drake.

Colours and shapes are split once, here, into a seen set (the training distribution) and an unseen set that no
seen scene ever uses; `unseen_object` scenes draw their task objects only from the unseen set. Dimensions match
`models/objects/generate.py`, which writes the SDFormat files named by the `*_url` functions.
"""

from __future__ import annotations

PACKAGE = "package://rover_drake_models/objects"

SEEN_COLORS = ("red", "green", "blue", "yellow")
UNSEEN_COLORS = ("orange", "purple", "cyan")
ALL_COLORS = SEEN_COLORS + UNSEEN_COLORS

SEEN_SHAPES = ("cube", "cuboid")
UNSEEN_SHAPES = ("cylinder", "hex_prism")
ALL_SHAPES = SEEN_SHAPES + UNSEEN_SHAPES

# Full extents (x, y, z) in the object's own frame, metres; a block rests with its frame at height z / 2.
BLOCK_EXTENTS = {
    "cube": (0.04, 0.04, 0.04),
    "cuboid": (0.03, 0.05, 0.04),
    "cylinder": (0.036, 0.036, 0.045),
    "hex_prism": (0.0346, 0.04, 0.04),  # flats face +-x: 2 R cos 30 deg across them
}
# The width the gripper closes on when its fingers close along the block's own x axis.
BLOCK_GRASP_WIDTH = {name: ext[0] for name, ext in BLOCK_EXTENTS.items()}
# Yaw symmetry of each shape (rad): a grasp yaw is the same grasp modulo this angle.
BLOCK_SYMMETRY = {"cube": 3.141592653589793 / 2, "cuboid": 3.141592653589793, "cylinder": 0.0,
                  "hex_prism": 3.141592653589793 / 3}

SHAPE_WORDS = {"cube": "cube", "cuboid": "block", "cylinder": "cylinder", "hex_prism": "hexagonal block"}

# Bowls (see generate.py BOWLS): frame at the bottom centre; a regular polygon of vertical wall plates.
# The small bowl is grasped across two opposite flats; the large one holds it.
BOWL_SMALL = {"outer": 0.032, "inner": 0.027, "bottom": 0.005, "height": 0.035, "segments": 12}
BOWL_LARGE = {"outer": 0.063, "inner": 0.058, "bottom": 0.006, "height": 0.041, "segments": 16}
BOWL_SMALL_GRASP_WIDTH = 2 * BOWL_SMALL["outer"]  # across two opposite flats
BOWL_SMALL_SYMMETRY = 2 * 3.141592653589793 / BOWL_SMALL["segments"]

# Button panel (see generate.py PANEL): frame at the housing's bottom centre.
PANEL_SIZE = (0.10, 0.08, 0.04)
BUTTON_RADIUS = 0.016
BUTTON_PROTRUSION = 0.012
BUTTON_TRAVEL = 0.012
BUTTON_PRESSED = 0.006  # joint position below -this counts as pressed (half the travel)

TARGET_SIZE = 0.09  # side of a target square


def _check(name: str, value: str, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; expected one of {', '.join(allowed)}")


def block_url(shape: str, color: str) -> str:
    _check("block shape", shape, ALL_SHAPES)
    _check("colour", color, ALL_COLORS)
    return f"{PACKAGE}/blocks/{shape}_{color}.sdf"


def bowl_url(size: str, color: str) -> str:
    _check("bowl size", size, ("small", "large"))
    _check("colour", color, ALL_COLORS)
    return f"{PACKAGE}/bowls/bowl_{size}_{color}.sdf"


def panel_url(color: str) -> str:
    _check("colour", color, ALL_COLORS)
    return f"{PACKAGE}/panels/button_panel_{color}.sdf"


def target_url(color: str) -> str:
    _check("colour", color, ALL_COLORS)
    return f"{PACKAGE}/targets/target_{color}.sdf"
