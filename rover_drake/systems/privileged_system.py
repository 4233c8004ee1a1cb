"""PrivilegedObservation: what a scripted expert sees beyond the cameras, as a Drake system."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer


class PrivilegedObservation(LeafSystem):
    """Computes `task.privileged(plant, plant_context, scene, gripper_width)` plus `"scene"` from the plant state.

    Input: `plant_state` (the station's full plant state [q, v]). Output: `privileged` (abstract dict, the
    observation's "privileged" entry). Parameter: `scene`. The gripper width is the sum of the arm's finger joint
    positions (as the station reports it), computed here from the plant state: the station's `gripper_width`
    port conservatively depends on the action input, which would close an algebraic loop.
    The plant context used for the kinematics is scratch memory kept in a cache entry of this system's Context,
    so the system holds no per-episode state.
    """

    def __init__(self, task: Any, plant, arm: str = "right",
                 finger_joints: tuple[str, ...] = ("left_finger_joint", "right_finger_joint")) -> None:
        super().__init__()
        if not callable(getattr(task, "privileged", None)):
            raise ValueError(f"{task!r} has no privileged(plant, plant_context, scene, gripper_width)")
        self._task = task
        self._plant = plant
        n = plant.num_multibody_states()
        self._state = self.DeclareVectorInputPort("plant_state", n)
        instance = plant.GetModelInstanceByName(arm)
        self._fingers = [plant.GetJointByName(name, instance) for name in finger_joints]
        self._scene = self.DeclareAbstractParameter(AbstractValue.Make(None))
        self._scratch = self.DeclareCacheEntry(
            "scratch plant context",
            ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                          calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self.DeclareAbstractOutputPort("privileged", lambda: AbstractValue.Make({}), self._calc)

    def set_scene(self, context, scene: Any) -> None:
        context.get_mutable_abstract_parameter(self._scene).set_value(scene)

    def _calc(self, context, output) -> None:
        scene = context.get_abstract_parameter(self._scene).get_value()
        if scene is None:
            raise ValueError("PrivilegedObservation has no scene; call set_scene(context, scene) first")
        # The scratch context is mutable storage, not a value: fetch it without triggering a recompute.
        plant_context = self._scratch.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()
        self._plant.SetPositionsAndVelocities(plant_context, np.asarray(self._state.Eval(context)))
        width = float(sum(j.GetOnePosition(plant_context) for j in self._fingers))
        out = dict(self._task.privileged(self._plant, plant_context, scene, width))
        out["scene"] = scene
        output.set_value(out)
