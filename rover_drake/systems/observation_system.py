"""ObservationSystem: the observation dict of docs/interfaces.md, built once per tick for every reader."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.station.lifetime import weak_callback
from rover_drake.interfaces import CAMERAS, STATE_DIM, make_observation


def image_to_rgb(image) -> np.ndarray:
    """A Drake ImageRgba8U as a contiguous uint8 [H, W, 3] array (the observation form)."""
    data = np.asarray(image.data)
    if data.ndim != 3 or data.shape[2] < 3:
        raise ValueError(f"expected an RGBA image [H, W, 4], got an array of shape {data.shape}")
    return np.ascontiguousarray(data[:, :, :3], dtype=np.uint8)


def default_privileged(value: Any, scene: Any) -> dict:
    """The privileged dict handed to scripted experts: whatever the `privileged` input carries (a dict, e.g. from
    PrivilegedObservation), plus the episode's scene."""
    out = dict(value) if isinstance(value, dict) else {"body_poses": value}
    if scene is not None:
        out["scene"] = scene
    return out


class ObservationSystem(LeafSystem):
    """Assembles `make_observation(images, state, instruction, time[, privileged])` from the station's ports.

    Input ports: `overhead`, `wrist` (ImageRgba8U; absent when `cameras=False`), `state` (vector 8) and, when
    `privileged=True`, `privileged` (any abstract value, e.g. PrivilegedObservation's dict).
    Output port: `observation` (abstract dict). Drake caches it, so the images are rendered and converted once per
    tick however many systems (PolicySystem, PrmSystem, a gym env) read it.
    Parameters (in the Context, the one place an episode keeps them): `instruction` (str) and `scene` (the task
    scene, handed to scripted experts inside `privileged`).
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(self, cameras: bool = True, privileged: bool = False,
                 privileged_fn: Callable[[Any, Any], dict] = default_privileged) -> None:
        super().__init__()
        self._cams = ({c: self.DeclareAbstractInputPort(c, AbstractValue.Make(ImageRgba8U())) for c in CAMERAS}
                      if cameras else {})
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        self._priv = self.DeclareAbstractInputPort("privileged", AbstractValue.Make(None)) if privileged else None
        self._privileged_fn = privileged_fn
        self._instruction = self.DeclareAbstractParameter(AbstractValue.Make(""))
        self._scene = self.DeclareAbstractParameter(AbstractValue.Make(None))
        self.DeclareAbstractOutputPort("observation", lambda: AbstractValue.Make({}), weak_callback(self._calc))

    @property
    def has_cameras(self) -> bool:
        return bool(self._cams)

    def set_instruction(self, context, instruction: str) -> None:
        if not isinstance(instruction, str):
            raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
        context.get_mutable_abstract_parameter(self._instruction).set_value(instruction)

    def set_scene(self, context, scene: Any) -> None:
        context.get_mutable_abstract_parameter(self._scene).set_value(scene)

    def set_episode(self, context, scene: Any) -> None:
        """The scene and its instruction, in one call."""
        self.set_scene(context, scene)
        self.set_instruction(context, scene.instruction)

    def _calc(self, context, output) -> None:
        images = {c: image_to_rgb(p.Eval(context)) for c, p in self._cams.items()} if self._cams else None
        privileged = None
        if self._priv is not None:
            value = self._priv.Eval(context) if self._priv.HasValue(context) else None
            privileged = self._privileged_fn(value, context.get_abstract_parameter(self._scene).get_value())
        output.set_value(make_observation(
            images, self._state.Eval(context), context.get_abstract_parameter(self._instruction).get_value(),
            context.get_time(), privileged))
