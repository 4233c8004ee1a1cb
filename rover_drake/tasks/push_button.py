"""push_button: press the named button.

Scene: two button panels (a grey housing welded to the table with one spring-loaded button on a prismatic joint,
`models/objects/panels/`), with buttons of two different colours; the instruction names one by colour, e.g.
"press the red button".

Conditions (regions in `rover_drake/tasks/regions.py`):
- seen: button colours red, green, blue or yellow; panel centres in SEEN_REGION (x 0.38..0.54, y -0.40..-0.12).
- unseen_position: the same colours; panel centres in UNSEEN_POSITION_REGION (the ring 2 cm outside it).
Panel yaws are uniform in [-30, 30] degrees.

Success: the target button is pressed in by more than half its 12 mm travel (joint position < -6 mm).
Failure: the other button is pressed that far (the wrong button), or an object left the table.
"""

from __future__ import annotations

import math

import numpy as np

from rover_drake.tasks import catalog
from rover_drake.tasks.base import Scene, SceneObject, Task, TABLE_TOP_Z
from rover_drake.tasks.expert_math import FINGERTIP_BELOW_TCP, funnel_height, funnel_xy, servo_action
from rover_drake.tasks.regions import SEEN_REGION, UNSEEN_POSITION_REGION, sample_separated

PANEL_CLEARANCE = 0.075  # radius kept free around a panel (its half-diagonal plus a little)
BUTTON_JOINT = "button_joint"
PRESS_DEPTH = 0.010  # the expert pushes the fingertips this far below the button's resting top
TEMPLATES = ("press the {color} button", "push the {color} button", "push down the {color} button")


def button_top_z(panel_z: float) -> float:
    """Height of the button's top at rest, for a panel whose frame (housing bottom) is at panel_z."""
    return panel_z + catalog.PANEL_SIZE[2] + catalog.BUTTON_PROTRUSION


class PushButton(Task):
    name = "push_button"
    conditions = ("seen", "unseen_position")
    time_limit = 15.0

    def _sample(self, rng: np.random.Generator, seed: int, condition: str) -> Scene:
        reg = UNSEEN_POSITION_REGION if condition == "unseen_position" else SEEN_REGION
        colors = rng.choice(catalog.SEEN_COLORS, size=2, replace=False)
        xy = sample_separated(rng, [reg] * 2, [PANEL_CLEARANCE] * 2)
        objects = tuple(
            SceneObject(f"panel_{i}", "panel", "button_panel", str(colors[i]), catalog.panel_url(str(colors[i])),
                        (float(xy[i][0]), float(xy[i][1]), TABLE_TOP_Z),
                        float(rng.uniform(-math.pi / 6, math.pi / 6)), fixed=True, body="base")
            for i in range(2)
        )
        k = int(rng.integers(2))
        instruction = str(rng.choice(TEMPLATES)).format(color=objects[k].color)
        return Scene(self.name, condition, seed, objects, {"object": objects[k].name}, instruction)

    def swapped_roles(self, scene: Scene) -> tuple[str, dict] | None:
        """The other button: "press the red button" -> "press the green button"."""
        named = scene.object(scene.target["object"])
        rival = next((o for o in scene.objects if o.name != named.name), None)
        words = f"{named.color} button"
        if rival is None or words not in scene.instruction:
            return None
        return scene.instruction.replace(words, f"{rival.color} button", 1), {"object": rival.name}

    def button_positions(self, plant, plant_context, scene: Scene) -> dict:
        return {o.name: float(plant.GetJointByName(BUTTON_JOINT, plant.GetModelInstanceByName(o.name))
                              .GetOnePosition(plant_context)) for o in scene.objects}

    def success(self, plant, plant_context, scene: Scene) -> bool:
        return self.button_positions(plant, plant_context, scene)[scene.target["object"]] < -catalog.BUTTON_PRESSED

    def failed(self, plant, plant_context, scene: Scene) -> bool:
        q = self.button_positions(plant, plant_context, scene)
        wrong = any(v < -catalog.BUTTON_PRESSED for k, v in q.items() if k != scene.target["object"])
        return wrong or super().failed(plant, plant_context, scene)

    def expert_action(self, scene: Scene, obs: dict, rise_first: bool = True) -> np.ndarray:
        """Close the gripper, come down over the button's centre along a funnel and push it in with the
        fingertips; the phase is only the tcp's offset from the button. `rise_first`: see
        `expert_math.funnel_xy`."""
        state = np.asarray(obs["state"], dtype=float)
        p, rpy = state[:3], state[3:6]
        panel = scene.object(scene.target["object"])
        press_z = button_top_z(panel.position[2]) - PRESS_DEPTH + FINGERTIP_BELOW_TCP
        dist = float(np.linalg.norm(np.asarray(panel.position[:2]) - p[:2]))
        z_goal = funnel_height(press_z, dist, 0.0, press_z + 0.10, tol=0.004, slope=3.0)
        xy_goal = funnel_xy(p, panel.position[:2], z_goal, dist, rise_first)
        return servo_action(p, rpy, np.append(xy_goal, z_goal), 0.0, close=True)
