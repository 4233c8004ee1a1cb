"""PrivilegedObservation: what a scripted expert sees beyond the cameras, as a Drake system."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rover_drake.station.lifetime import weak_callback


class PrivilegedObservation(LeafSystem):
    """Computes `task.privileged(plant, plant_context, scene, gripper_width)` plus `"scene"` from the plant state.

    Input: `plant_state` (the station's full plant state [q, v]). Output: `privileged` (abstract dict, the
    observation's "privileged" entry). Parameter: `scene`. The gripper width is the sum of the arm's finger joint
    positions (as the station reports it), computed here from the plant state: the station's `gripper_width`
    port conservatively depends on the action input, which would close an algebraic loop.
    The plant context used for the kinematics is scratch memory kept in a cache entry of this system's Context,
    so the system holds no per-episode state.
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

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
        # positions in the state vector, not Joint objects (a Joint holds the plant from C++)
        self._fingers = [plant.GetJointByName(name, instance).position_start() for name in finger_joints]
        self._scene = self.DeclareAbstractParameter(AbstractValue.Make(None))
        self._scratch = self.DeclareCacheEntry(
            "scratch plant context",
            ValueProducer(allocate=AbstractValue.Make(plant.CreateDefaultContext()).Clone,
                          calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()},
        ).cache_index()  # the index: a stored CacheEntry would hold the system from C++
        self.DeclareAbstractOutputPort("privileged", lambda: AbstractValue.Make({}), weak_callback(self._calc))

    def set_scene(self, context, scene: Any) -> None:
        context.get_mutable_abstract_parameter(self._scene).set_value(scene)

    def _calc(self, context, output) -> None:
        scene = context.get_abstract_parameter(self._scene).get_value()
        if scene is None:
            raise ValueError("PrivilegedObservation has no scene; call set_scene(context, scene) first")
        # The scratch context is mutable storage, not a value: fetch it without triggering a recompute.
        scratch = self.get_cache_entry(self._scratch).get_mutable_cache_entry_value(context)
        plant_context = scratch.GetMutableValueOrThrow()
        x = np.asarray(self._state.Eval(context))
        self._plant.SetPositionsAndVelocities(plant_context, x)
        width = float(sum(x[i] for i in self._fingers))  # the fingers' q (the state starts with q)
        out = dict(self._task.privileged(self._plant, plant_context, scene, width))
        out["scene"] = scene
        output.set_value(out)
