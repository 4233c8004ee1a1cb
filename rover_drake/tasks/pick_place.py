"""pick_place: put the named block in the named target square.

Scene: two blocks (the target block and a distractor of another colour) and two target squares of two different
colours painted on the table (visual only). The instruction names one block by colour and shape and one square by
colour, e.g. "put the red cube in the blue square".

Conditions (regions in `rover_drake/tasks/regions.py`, colours and shapes in `catalog.py`):
- seen: blocks are cubes or cuboids in red, green, blue or yellow; every object's centre lies in SEEN_REGION
  (x 0.38..0.54 m, y -0.40..-0.12 m).
- unseen_object: as seen, but both blocks are cylinders or hexagonal prisms in orange, purple or cyan (never a
  seen shape or colour). The squares keep the seen colours.
- unseen_position: seen blocks and colours, every object's centre in UNSEEN_POSITION_REGION, a ring 2 cm outside
  the seen rectangle (x 0.32..0.64, y -0.50..-0.02 minus x 0.36..0.56, y -0.42..-0.10).
Block yaws are uniform in [-pi, pi).

Success: the target block's centre is inside the target square, it rests on the table (its centre no higher than
its largest half-extent + 5 mm above the top), it is still (speed < 5 cm/s) and the gripper no longer touches it.
Failure: a block falls off or below the table.
"""

from __future__ import annotations

import math

import numpy as np

from rover_drake.tasks import catalog
from rover_drake.tasks.base import Scene, SceneObject, Task, TABLE_TOP_Z, robot_bodies, swap_words, touching
from rover_drake.tasks.expert_math import (FINGERTIP_BELOW_TCP, funnel_height, funnel_xy, grasp_yaw, servo_action,
                                           yaw_error)
from rover_drake.tasks.regions import SEEN_REGION, UNSEEN_POSITION_REGION, sample_separated

BLOCK_CLEARANCE = 0.045  # radius kept free around a block (the open fingers reach 5.7 cm from its centre)
SQUARE_CLEARANCE = 0.065  # half-diagonal of a 9 cm square
TEMPLATES = (
    "put the {block} in the {square} square",
    "place the {block} on the {square} square",
    "move the {block} to the {square} square",
    "pick up the {block} and put it in the {square} square",
)

# Expert heights (tcp above the table top, m).
APPROACH_RISE = 0.10
CARRY_HEIGHT = 0.13


def block_grasp_height(shape: str) -> float:
    """The tcp height above the table at which the fingers grasp a block: pads centred, fingertips off the table."""
    return max(catalog.BLOCK_EXTENTS[shape][2] / 2, FINGERTIP_BELOW_TCP + 0.007)


class PickPlace(Task):
    name = "pick_place"
    conditions = ("seen", "unseen_object", "unseen_position")
    time_limit = 25.0

    def _sample(self, rng: np.random.Generator, seed: int, condition: str) -> Scene:
        if condition == "unseen_object":
            colors, shapes = catalog.UNSEEN_COLORS, catalog.UNSEEN_SHAPES
        else:
            colors, shapes = catalog.SEEN_COLORS, catalog.SEEN_SHAPES
        reg = UNSEEN_POSITION_REGION if condition == "unseen_position" else SEEN_REGION
        block_colors = rng.choice(colors, size=2, replace=False)
        block_shapes = rng.choice(shapes, size=2, replace=True)
        square_colors = rng.choice(catalog.SEEN_COLORS, size=2, replace=False)
        xy = sample_separated(rng, [reg] * 4, [BLOCK_CLEARANCE] * 2 + [SQUARE_CLEARANCE] * 2)
        objects = []
        for i in range(2):
            shape, color = str(block_shapes[i]), str(block_colors[i])
            z = TABLE_TOP_Z + catalog.BLOCK_EXTENTS[shape][2] / 2
            objects.append(SceneObject(f"block_{i}", "block", shape, color, catalog.block_url(shape, color),
                                       (float(xy[i][0]), float(xy[i][1]), z), float(rng.uniform(-math.pi, math.pi))))
        for i in range(2):
            color = str(square_colors[i])
            objects.append(SceneObject(f"square_{i}", "target", "square", color, catalog.target_url(color),
                                       (float(xy[2 + i][0]), float(xy[2 + i][1]), TABLE_TOP_Z), 0.0, fixed=True))
        block, square = objects[0], objects[2 + int(rng.integers(2))]
        words = self.block_words(block)
        instruction = str(rng.choice(TEMPLATES)).format(block=words, square=square.color)
        return Scene(self.name, condition, seed, tuple(objects), {"object": block.name, "place": square.name},
                     instruction)

    def counterfactual(self, scene: Scene) -> tuple[str, str] | None:
        """The same instruction naming the other block (the two always differ in colour), e.g. "put the red cube
        in the blue square" -> "put the green block in the blue square"; the place is unchanged."""
        named = scene.object(scene.target["object"])
        others = [o for o in scene.objects if o.kind == "block" and o.name != named.name]
        words = self.block_words(named)
        if len(others) != 1 or words not in scene.instruction:
            return None
        return scene.instruction.replace(words, self.block_words(others[0]), 1), others[0].name

    def swapped_roles(self, scene: Scene) -> tuple[str, dict] | None:
        """The other block and the other square, e.g. "put the red cube in the blue square" -> "put the green
        block in the yellow square"."""
        named, place = scene.object(scene.target["object"]), scene.object(scene.target["place"])
        rivals = [next((o for o in scene.objects if o.kind == x.kind and o.name != x.name), None)
                  for x in (named, place)]
        if None in rivals:
            return None
        text = swap_words(scene.instruction, [(self.block_words(named), self.block_words(rivals[0])),
                                              (f"{place.color} square", f"{rivals[1].color} square")])
        return None if text is None else (text, {"object": rivals[0].name, "place": rivals[1].name})

    @staticmethod
    def block_words(obj: SceneObject) -> str:
        """How instructions name a block: its colour and shape word ("red cube", "blue hexagonal block")."""
        return f"{obj.color} {catalog.SHAPE_WORDS[obj.shape]}"

    # -- predicates -----------------------------------------------------------------------------------------
    @staticmethod
    def block_in_square(block_xyz, shape: str, square_xyz) -> bool:
        """Centre inside the square, and resting on the table (not held above it)."""
        half = catalog.TARGET_SIZE / 2
        d = np.asarray(block_xyz[:2]) - np.asarray(square_xyz[:2])
        low = block_xyz[2] <= TABLE_TOP_Z + max(catalog.BLOCK_EXTENTS[shape]) / 2 + 0.005
        return bool(np.all(np.abs(d) <= half) and low)

    def success(self, plant, plant_context, scene: Scene) -> bool:
        obj = scene.object(scene.target["object"])
        st = self.object_states(plant, plant_context, scene)[obj.name]
        square = scene.object(scene.target["place"])
        if not self.block_in_square(st["position"], obj.shape, square.position):
            return False
        if np.linalg.norm(st["velocity"]) > 0.05:
            return False
        body = plant.GetBodyByName(obj.body, plant.GetModelInstanceByName(obj.name))
        return not touching(plant, plant_context, body, robot_bodies(plant))

    # -- scripted expert ------------------------------------------------------------------------------------
    def expert_action(self, scene: Scene, obs: dict, rise_first: bool = True) -> np.ndarray:
        """Grasp the target block from above, carry it over the square, set it down and let go.

        The phase comes from the world alone: holding (gripper closed on a block-wide gap near the block),
        closing (closed at the grasp pose, the gap still wider than the block), or free. `rise_first`: see
        `pick_and_place_action`.
        """
        state = np.asarray(obs["state"], dtype=float)
        priv = obs["privileged"]
        p, rpy, closed = state[:3], state[3:6], state[7] > 0.5
        obj = scene.object(scene.target["object"])
        st = priv["objects"][obj.name]
        b = np.asarray(st["position"], dtype=float)
        square = np.asarray(scene.object(scene.target["place"]).position, dtype=float)
        width = float(priv["gripper_width"])
        table = float(priv.get("table_z", TABLE_TOP_Z))
        gw = catalog.BLOCK_GRASP_WIDTH[obj.shape]
        grasp_z = table + block_grasp_height(obj.shape)
        return pick_and_place_action(p, rpy, closed, width, b, float(st["rpy"][2]), gw,
                                     catalog.BLOCK_SYMMETRY[obj.shape], grasp_z, square[:2],
                                     place_z=grasp_z + 0.003, carry_z=table + CARRY_HEIGHT,
                                     done=self.block_in_square(b, obj.shape, square), rise_first=rise_first)


def pick_and_place_action(p, rpy, closed: bool, width: float, obj_xyz, obj_yaw: float, grasp_width: float,
                          symmetry: float, grasp_z: float, place_xy, place_z: float, carry_z: float,
                          done: bool, grasp_offset_xy=(0.0, 0.0), rise_first: bool = True) -> np.ndarray:
    """One tick of the top-down pick-and-place expert, a function of the current world only.

    `grasp_z`/`place_z`: tcp heights of the grasp and of the release; `carry_z`: tcp height while travelling;
    `done`: the object already lies at the goal (then the gripper opens and backs off upward).
    `rise_first`: see `expert_math.funnel_xy`.
    """
    p = np.asarray(p, dtype=float)
    yaw = float(rpy[2])
    obj_xyz = np.asarray(obj_xyz, dtype=float)
    near_tcp = np.linalg.norm(obj_xyz[:2] - p[:2]) < 0.02 and -0.06 < obj_xyz[2] - p[2] < 0.03
    held = closed and grasp_width - 0.010 < width < grasp_width + 0.004 and near_tcp
    if held:
        e = place_xy - obj_xyz[:2]
        dist = float(np.linalg.norm(e))
        if dist < 0.006 and p[2] < place_z + 0.006:
            return servo_action(p, rpy, p, yaw, close=False)  # set down: let go
        z_goal = funnel_height(place_z, dist, 0.0, carry_z, tol=0.004, slope=3.0)
        xy_goal = funnel_xy(p, p[:2] + e, z_goal, dist, rise_first)
        return servo_action(p, rpy, np.append(xy_goal, z_goal), yaw, close=True)
    if done:
        return servo_action(p, rpy, np.append(p[:2], carry_z), yaw, close=False)
    target_yaw = grasp_yaw(obj_yaw, symmetry, yaw)
    g_xy = obj_xyz[:2] + np.asarray(grasp_offset_xy)
    dist = float(np.linalg.norm(g_xy - p[:2]))
    at_grasp = dist < 0.012 and abs(p[2] - grasp_z) < 0.01
    if closed:
        if at_grasp and width > grasp_width - 0.010:
            return servo_action(p, rpy, p, yaw, close=True)  # still closing on the object: hold still
        return servo_action(p, rpy, p + np.array([0.0, 0.0, 0.02]), yaw, close=False)  # missed: open, back off
    ye = yaw_error(rpy, target_yaw)
    z_goal = funnel_height(grasp_z, dist, ye, grasp_z + APPROACH_RISE, tol=0.004, slope=3.0)
    if width < grasp_width + 0.015:
        z_goal = max(z_goal, p[2])  # fingers not open yet: do not descend onto the object
    if dist < 0.005 and ye < 0.05 and abs(p[2] - grasp_z) < 0.005 and width >= grasp_width + 0.015:
        return servo_action(p, rpy, p, target_yaw, close=True)
    xy_goal = funnel_xy(p, g_xy, z_goal, dist, rise_first)
    return servo_action(p, rpy, np.append(xy_goal, z_goal), target_yaw, close=False)

