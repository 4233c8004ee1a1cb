"""stack_bowls: put the small bowl into the large bowl, centred.

Scene: a small bowl (6.4 cm across its flats, graspable across them) and a large bowl (12.6 cm), of two different
colours (`models/objects/bowls/`); the instruction names both by colour, e.g. "stack the red bowl in the blue bowl".

Conditions (regions in `rover_drake/tasks/regions.py`):
- seen: colours red, green, blue or yellow; bowl centres in SEEN_REGION (x 0.38..0.54, y -0.40..-0.12).
- unseen_position: the same colours; bowl centres in UNSEEN_POSITION_REGION (the ring 2 cm outside it).
Bowl yaws are uniform in [-pi, pi).

Success: the small bowl's centre is within 2 cm (horizontally) of the large bowl's, its bottom rests on the
large bowl's floor (within 1.5 cm above it), both bowls are upright (tilt < 15 degrees), the small bowl is still
(speed < 5 cm/s) and the gripper no longer touches it. Failure: a bowl falls off or below the table.
"""

from __future__ import annotations

import math

import numpy as np

from rover_drake.tasks import catalog
from rover_drake.tasks.base import Scene, SceneObject, Task, TABLE_TOP_Z, robot_bodies, swap_words, touching
from rover_drake.tasks.expert_math import FINGERTIP_BELOW_TCP
from rover_drake.tasks.pick_place import pick_and_place_action
from rover_drake.tasks.regions import SEEN_REGION, UNSEEN_POSITION_REGION, sample_separated

SMALL_CLEARANCE = 0.06  # the small bowl plus the open fingers around it
LARGE_CLEARANCE = 0.075
GRASP_HEIGHT = FINGERTIP_BELOW_TCP + 0.005  # tcp above the small bowl's bottom: fingertips 5 mm above it
CARRY_HEIGHT = 0.15  # tcp above the table while carrying: the small bowl clears the large bowl's rim
MAX_TILT = math.radians(15)
TEMPLATES = (
    "stack the {top} bowl in the {base} bowl",
    "put the {top} bowl into the {base} bowl",
    "place the {top} bowl inside the {base} bowl",
    "nest the {top} bowl in the {base} bowl",
)


def _tilt(rpy) -> float:
    """The angle between a body's z axis and the world's (roll-pitch-yaw in radians)."""
    r, p = float(rpy[0]), float(rpy[1])
    return math.acos(max(-1.0, min(1.0, math.cos(r) * math.cos(p))))


class StackBowls(Task):
    name = "stack_bowls"
    conditions = ("seen", "unseen_position")
    time_limit = 25.0

    def _sample(self, rng: np.random.Generator, seed: int, condition: str) -> Scene:
        reg = UNSEEN_POSITION_REGION if condition == "unseen_position" else SEEN_REGION
        colors = rng.choice(catalog.SEEN_COLORS, size=2, replace=False)
        # The large bowl first: it is the harder one to place.
        xy = sample_separated(rng, [reg] * 2, [LARGE_CLEARANCE, SMALL_CLEARANCE])
        large = SceneObject("bowl_large", "bowl", "large", str(colors[0]), catalog.bowl_url("large", str(colors[0])),
                            (float(xy[0][0]), float(xy[0][1]), TABLE_TOP_Z), float(rng.uniform(-math.pi, math.pi)))
        small = SceneObject("bowl_small", "bowl", "small", str(colors[1]), catalog.bowl_url("small", str(colors[1])),
                            (float(xy[1][0]), float(xy[1][1]), TABLE_TOP_Z), float(rng.uniform(-math.pi, math.pi)))
        instruction = str(rng.choice(TEMPLATES)).format(top=small.color, base=large.color)
        return Scene(self.name, condition, seed, (large, small), {"object": small.name, "place": large.name},
                     instruction)

    def swapped_roles(self, scene: Scene) -> tuple[str, dict] | None:
        """The two bowls trade roles: "put the red bowl into the blue bowl" -> "put the blue bowl into the red
        bowl" (the words then name the large bowl to lift; a grounding label, not a task the expert can do)."""
        top, base = scene.object(scene.target["object"]), scene.object(scene.target["place"])
        a, b = f"{top.color} bowl", f"{base.color} bowl"
        text = swap_words(scene.instruction, [(a, b), (b, a)])
        return None if text is None else (text, {"object": base.name, "place": top.name})

    @staticmethod
    def nested(small_xyz, small_rpy, large_xyz, large_rpy) -> bool:
        """The geometric part of success: centred, resting on the large bowl's floor, both upright."""
        d = float(np.linalg.norm(np.asarray(small_xyz[:2]) - np.asarray(large_xyz[:2])))
        floor = large_xyz[2] + catalog.BOWL_LARGE["bottom"]
        return bool(d < 0.02 and floor - 0.005 < small_xyz[2] < floor + 0.015
                    and _tilt(small_rpy) < MAX_TILT and _tilt(large_rpy) < MAX_TILT)

    def success(self, plant, plant_context, scene: Scene) -> bool:
        st = self.object_states(plant, plant_context, scene)
        s, l = st[scene.target["object"]], st[scene.target["place"]]
        if not self.nested(s["position"], s["rpy"], l["position"], l["rpy"]):
            return False
        if np.linalg.norm(s["velocity"]) > 0.05:
            return False
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(scene.target["object"]))
        return not touching(plant, plant_context, body, robot_bodies(plant))

    def expert_action(self, scene: Scene, obs: dict, rise_first: bool = True) -> np.ndarray:
        """Grasp the small bowl across two opposite flats, carry it over the large bowl, lower it onto the large
        bowl's floor and let go (the same world-inferred phases as the pick-and-place expert)."""
        state = np.asarray(obs["state"], dtype=float)
        priv = obs["privileged"]
        p, rpy, closed = state[:3], state[3:6], state[7] > 0.5
        s = priv["objects"][scene.target["object"]]
        l = priv["objects"][scene.target["place"]]
        s_xyz = np.asarray(s["position"], dtype=float)
        l_xyz = np.asarray(l["position"], dtype=float)
        table = float(priv.get("table_z", TABLE_TOP_Z))
        # The bowl frame is at its bottom: grasp relative to that, place relative to the large bowl's floor.
        grasp_z = s_xyz[2] + GRASP_HEIGHT
        place_z = l_xyz[2] + catalog.BOWL_LARGE["bottom"] + GRASP_HEIGHT + 0.003
        centre = s_xyz + np.array([0.0, 0.0, GRASP_HEIGHT])  # the point the tcp holds
        return pick_and_place_action(p, rpy, closed, float(priv["gripper_width"]), centre, float(s["rpy"][2]),
                                     catalog.BOWL_SMALL_GRASP_WIDTH, catalog.BOWL_SMALL_SYMMETRY, grasp_z,
                                     l_xyz[:2], place_z=place_z, carry_z=table + CARRY_HEIGHT,
                                     done=self.nested(s_xyz, s["rpy"], l_xyz, l["rpy"]), rise_first=rise_first)
