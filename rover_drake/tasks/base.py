"""What every task shares: the Scene it samples, its conditions, and the Drake glue that puts a scene into the
station (model directives), sets the initial poses, reads object poses back and decides "off the table".

Scene sampling itself is pure numpy (each task's `_sample`); only the methods taking a plant touch Drake.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective

from rover_drake.station.station import TABLE_CENTER_XY, TABLE_SIZE_XY, TABLE_TOP_Z

CONDITIONS = ("seen", "unseen_object", "unseen_position")

# The station's default table (rover_drake/station/default_scenario.yaml): the task regions are laid out on it.
TABLE_X = (TABLE_CENTER_XY[0] - TABLE_SIZE_XY[0] / 2, TABLE_CENTER_XY[0] + TABLE_SIZE_XY[0] / 2)
TABLE_Y = (TABLE_CENTER_XY[1] - TABLE_SIZE_XY[1] / 2, TABLE_CENTER_XY[1] + TABLE_SIZE_XY[1] / 2)
# An object whose origin drops this far below the table top, or leaves the table's footprint, has failed.
FALL_MARGIN = 0.03


@dataclass(frozen=True)
class SceneObject:
    """One task object: a model instance named `name` built from `url`, resting upright at `position`, `yaw`."""

    name: str
    kind: str  # "block", "target", "panel", "bowl"
    shape: str
    color: str
    url: str
    position: tuple[float, float, float]
    yaw: float
    fixed: bool = False  # welded to the world (targets and panels), else a free body
    body: str = "body"  # the model's body whose pose `position`/`yaw` give

    def transform(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(0.0, 0.0, self.yaw), np.asarray(self.position, dtype=float))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["position"] = [float(v) for v in self.position]
        d["yaw"] = float(self.yaw)
        return d


@dataclass(frozen=True)
class Scene:
    """A sampled task instance: its objects and initial poses, the target (names of objects) and instruction."""

    task: str
    condition: str
    seed: int
    objects: tuple[SceneObject, ...]
    target: dict = field(default_factory=dict)
    instruction: str = ""

    def object(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"scene has no object {name!r}; it has {[o.name for o in self.objects]}")

    def to_dict(self) -> dict:
        return {
            "task": self.task,
            "condition": self.condition,
            "seed": int(self.seed),
            "objects": [o.to_dict() for o in self.objects],
            "target": dict(self.target),
            "instruction": self.instruction,
        }

    @staticmethod
    def from_dict(d: dict) -> "Scene":
        objs = tuple(SceneObject(**{**o, "position": tuple(o["position"])}) for o in d["objects"])
        return Scene(d["task"], d["condition"], int(d["seed"]), objs, dict(d["target"]), d["instruction"])


def swap_words(text: str, pairs) -> str | None:
    """`text` with each (a, b) of `pairs` replaced once, all at the same time (so that a b that is another pair's
    a is not replaced again: two names can trade places); None where some a is not in `text`."""
    if any(a not in text for a, _ in pairs):
        return None
    for i, (a, _) in enumerate(pairs):  # through placeholders
        text = text.replace(a, f"\0{i}\0", 1)
    for i, (_, b) in enumerate(pairs):
        text = text.replace(f"\0{i}\0", b)
    return text


def _schema_transform(position, yaw: float) -> Transform:
    t = Transform()
    t.translation = [float(v) for v in position]
    r = Rotation()
    r.set_rpy_deg([0.0, 0.0, math.degrees(yaw)])
    t.rotation = r
    return t


def object_directives(obj: SceneObject) -> list[ModelDirective]:
    """The model directives that add `obj` to a scenario: a free body with its default pose, or a weld."""
    if obj.fixed:
        return [
            ModelDirective(add_model=AddModel(name=obj.name, file=obj.url)),
            ModelDirective(add_weld=AddWeld(parent="world", child=f"{obj.name}::{obj.body}",
                                            X_PC=_schema_transform(obj.position, obj.yaw))),
        ]
    pose = {obj.body: _schema_transform(obj.position, obj.yaw)}
    return [ModelDirective(add_model=AddModel(name=obj.name, file=obj.url, default_free_body_pose=pose))]


class Task:
    """The base of the three tasks. Subclasses set `name`, `conditions`, `time_limit` and implement `_sample`,
    `success` and `expert_action`."""

    name: str = ""
    conditions: tuple[str, ...] = CONDITIONS
    time_limit: float = 20.0  # sim seconds

    # -- scenes (pure) --------------------------------------------------------------------------------------
    def check_condition(self, condition: str) -> str:
        if condition not in CONDITIONS:
            raise ValueError(f"unknown condition {condition!r}; expected one of {', '.join(CONDITIONS)}")
        if condition not in self.conditions:
            raise ValueError(f"task {self.name!r} has no condition {condition!r}; it has {', '.join(self.conditions)}")
        return condition

    def sample_scene(self, seed: int, condition: str = "seen") -> Scene:
        """The scene of `seed` under `condition`: the same seed always gives the same scene."""
        self.check_condition(condition)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        # Task and condition enter the seed so that their scenes are not correlated with each other.
        ss = np.random.SeedSequence([int(seed), zlib.crc32(self.name.encode()), CONDITIONS.index(condition)])
        return self._sample(np.random.default_rng(ss), int(seed), condition)

    def _sample(self, rng: np.random.Generator, seed: int, condition: str) -> Scene:
        raise NotImplementedError

    def counterfactual(self, scene: Scene) -> tuple[str, str] | None:
        """The scene's instruction rewritten to name another of its objects, and that object's name: the same
        first frame under other words, for grounding losses. None where the task has no such rewrite."""
        return None

    def swapped_roles(self, scene: Scene) -> tuple[str, dict] | None:
        """The instruction with every named object's words exchanged for its rival's (the other object it could
        be confused with), and the target those words then name: the same pixels under words that point
        elsewhere, for a locator's grounding. None where the task has no such rewrite."""
        return None

    # -- Drake glue -----------------------------------------------------------------------------------------
    def add_to_scenario(self, scenario, scene: Scene):
        """Appends the scene's objects to `scenario.directives` (in place) and returns the scenario."""
        if scene.task != self.name:
            raise ValueError(f"scene is for task {scene.task!r}, not {self.name!r}")
        for obj in scene.objects:
            scenario.directives.extend(object_directives(obj))
        return scenario

    def set_initial_state(self, plant, plant_context, scene: Scene) -> None:
        """Puts every free object at its sampled pose, at rest, and every object joint (a button) at zero."""
        for obj in scene.objects:
            inst = plant.GetModelInstanceByName(obj.name)
            if obj.fixed:
                # A welded model has no free body; its joints (a button) start at rest at zero.
                if plant.num_positions(inst):
                    plant.SetPositions(plant_context, inst, np.zeros(plant.num_positions(inst)))
                    plant.SetVelocities(plant_context, inst, np.zeros(plant.num_velocities(inst)))
                continue
            body = plant.GetBodyByName(obj.body, inst)
            plant.SetFreeBodyPose(plant_context, body, obj.transform())
            plant.SetFreeBodySpatialVelocity(plant_context, body, _zero_velocity())

    def object_states(self, plant, plant_context, scene: Scene) -> dict:
        """name -> {"position" [3], "rpy" [3], "velocity" [3] (linear, world)} of each object's body."""
        out = {}
        for obj in scene.objects:
            body = plant.GetBodyByName(obj.body, plant.GetModelInstanceByName(obj.name))
            X = plant.EvalBodyPoseInWorld(plant_context, body)
            V = plant.EvalBodySpatialVelocityInWorld(plant_context, body)
            out[obj.name] = {
                "position": np.array(X.translation()),
                "rpy": RollPitchYaw(X.rotation()).vector(),
                "velocity": np.array(V.translational()),
            }
        return out

    def privileged(self, plant, plant_context, scene: Scene, gripper_width: float) -> dict:
        """What a scripted expert may see beyond the cameras: object states, joint states, finger gap, table."""
        return {
            "objects": self.object_states(plant, plant_context, scene),
            "joints": self.object_joint_positions(plant, plant_context, scene),
            "gripper_width": float(gripper_width),
            "table_z": TABLE_TOP_Z,
        }

    def object_joint_positions(self, plant, plant_context, scene: Scene) -> dict:
        """name -> joint position for every 1-DoF joint of the scene's objects (the buttons)."""
        out = {}
        for obj in scene.objects:
            inst = plant.GetModelInstanceByName(obj.name)
            for j in plant.GetJointIndices(inst):
                joint = plant.get_joint(j)
                if joint.num_positions() == 1:
                    out[f"{obj.name}/{joint.name()}"] = float(joint.GetOnePosition(plant_context))
        return out

    def failed(self, plant, plant_context, scene: Scene) -> bool:
        """True when a free object fell below the table top or left the table's footprint."""
        for obj in scene.objects:
            if obj.fixed:
                continue
            body = plant.GetBodyByName(obj.body, plant.GetModelInstanceByName(obj.name))
            p = plant.EvalBodyPoseInWorld(plant_context, body).translation()
            if p[2] < TABLE_TOP_Z - FALL_MARGIN:
                return True
            if not (TABLE_X[0] <= p[0] <= TABLE_X[1] and TABLE_Y[0] <= p[1] <= TABLE_Y[1]):
                return True
        return False

    def success(self, plant, plant_context, scene: Scene) -> bool:
        raise NotImplementedError

    def expert_action(self, scene: Scene, obs: dict, rise_first: bool = True) -> np.ndarray:
        """The scripted expert's 7-D action. `rise_first=False` drops its rise-in-place-when-low-and-far rule (for
        labels at states a policy reached; the expert executes with it)."""
        raise NotImplementedError


def _zero_velocity():
    from pydrake.multibody.math import SpatialVelocity

    return SpatialVelocity(np.zeros(3), np.zeros(3))


def touching(plant, plant_context, body_a, bodies_b) -> bool:
    """True when body_a is in contact with any of bodies_b (the plant's contact results, point or hydroelastic)."""
    results = plant.get_contact_results_output_port().Eval(plant_context)
    b_idx = {b.index() for b in bodies_b}
    a = body_a.index()
    pairs = []
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        pairs.append({info.bodyA_index(), info.bodyB_index()})
    if results.num_hydroelastic_contacts():
        inspector = plant.get_geometry_query_input_port().Eval(plant_context).inspector()
        for i in range(results.num_hydroelastic_contacts()):
            surface = results.hydroelastic_contact_info(i).contact_surface()
            pairs.append({plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()
                          for g in (surface.id_M(), surface.id_N())})
    return any(a in pair and pair & b_idx for pair in pairs)


def robot_bodies(plant, arm: str = "right") -> list:
    """Every body of one of the station's arms (its model instance, gripper included); [] if there is none."""
    if not plant.HasModelInstanceNamed(arm):
        return []
    return [plant.get_body(i) for i in plant.GetBodyIndices(plant.GetModelInstanceByName(arm))]
