"""ObservationSystem: the observation dict of docs/interfaces.md, built once per tick for every reader."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.interfaces import CAMERAS, STATE_DIM, make_observation
from rover_drake.station.lifetime import weak_callback


def image_to_rgb(image) -> np.ndarray:
    """A Drake ImageRgba8U as a contiguous uint8 [H, W, 3] array (the observation form)."""
    data = np.asarray(image.data)
    if data.ndim != 3 or data.shape[2] < 3:
        raise ValueError(f"expected an RGBA image [H, W, 4], got an array of shape {data.shape}")
    return np.ascontiguousarray(data[:, :, :3], dtype=np.uint8)


class ObservationSystem(LeafSystem):
    """Assembles `make_observation(images, state, instruction, time[, privileged])` from the station's ports.

    Input ports: `overhead`, `wrist` (ImageRgba8U; absent when `cameras=False`), `state` (vector 8) and, when
    `privileged=True`, `privileged` (PrivilegedObservation's dict, which carries the scene: it is passed through
    as `obs["privileged"]`).
    Output port: `observation` (abstract dict). Drake caches it, so the images are rendered and converted once per
    tick however many systems (PolicySystem, PrmSystem, a gym env) read it.
    Parameter (in the Context, the one place an episode keeps it): `instruction` (str). The episode's scene lives in
    PrivilegedObservation alone.
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(self, cameras: bool = True, privileged: bool = False) -> None:
        super().__init__()
        self._cams = ({c: self.DeclareAbstractInputPort(c, AbstractValue.Make(ImageRgba8U())) for c in CAMERAS}
                      if cameras else {})
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        self._priv = self.DeclareAbstractInputPort("privileged", AbstractValue.Make(None)) if privileged else None
        self._instruction = self.DeclareAbstractParameter(AbstractValue.Make(""))
        self.DeclareAbstractOutputPort("observation", lambda: AbstractValue.Make({}), weak_callback(self._calc))

    @property
    def has_cameras(self) -> bool:
        return bool(self._cams)

    def set_instruction(self, context, instruction: str) -> None:
        if not isinstance(instruction, str):
            raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
        context.get_mutable_abstract_parameter(self._instruction).set_value(instruction)

    def _calc(self, context, output) -> None:
        images = {c: image_to_rgb(p.Eval(context)) for c, p in self._cams.items()} if self._cams else None
        privileged = None
        if self._priv is not None and self._priv.HasValue(context):
            value = self._priv.Eval(context)
            if not isinstance(value, dict):
                raise ValueError(f"ObservationSystem: the `privileged` input must carry a dict (PrivilegedObservation's "
                                 f"object states and scene), got {type(value).__name__}")
            privileged = value
        output.set_value(make_observation(
            images, self._state.Eval(context), context.get_abstract_parameter(self._instruction).get_value(),
            context.get_time(), privileged))
