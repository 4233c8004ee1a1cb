"""PrmSystem: the process reward model's perception cache, computed once per control tick."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import AbstractParameterIndex, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.systems.common import PrmHandle, Stopwatch, check_control_period, image_to_rgb, tick_index

STATE_DIM = 8
CAMERAS = ("overhead", "wrist")


class PrmSystem(LeafSystem):
    """Wraps a PRM (`pre_encode(obs) -> cache`, `score(cache, actions) -> (rewards, dirs)`).

    Input ports: `overhead`, `wrist` (ImageRgba8U), `state` (vector 8). Parameter: `instruction` (str).
    Output port: `prm` (abstract `PrmHandle`): the PRM plus this tick's `pre_encode` result. Drake caches the output
    value, and it depends only on the observation inputs, time and the instruction, so `pre_encode` runs once per
    control tick however many candidates (and scoring calls) the selector makes; the tensors live in that cache
    entry, not in state. The output is computed only when pulled: a loop without RoVer never encodes.
    """

    def __init__(self, prm: Any, control_period: float = 0.1) -> None:
        super().__init__()
        for name in ("pre_encode", "score"):
            if not callable(getattr(prm, name, None)):
                raise ValueError(f"{type(prm).__name__} is not a PRM: it needs {name}() "
                                 "(pre_encode(obs) -> cache, score(cache, actions[K, 7]) -> (rewards, dirs))")
        self._prm = prm
        self._dt = check_control_period(control_period)
        self._cams = {c: self.DeclareAbstractInputPort(c, AbstractValue.Make(ImageRgba8U())) for c in CAMERAS}
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        self._instruction = self.DeclareAbstractParameter(AbstractValue.Make(""))
        prereqs = {p.ticket() for p in (*self._cams.values(), self._state)}
        prereqs |= {self.time_ticket(), self.abstract_parameter_ticket(AbstractParameterIndex(self._instruction))}
        self.DeclareAbstractOutputPort("prm", lambda: AbstractValue.Make(PrmHandle()), self._calc,
                                       prerequisites_of_calc=prereqs)

    @property
    def prm(self) -> Any:
        return self._prm

    def set_instruction(self, context, instruction: str) -> None:
        if not isinstance(instruction, str):
            raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
        context.get_mutable_abstract_parameter(self._instruction).set_value(instruction)

    def _calc(self, context, output) -> None:
        sw = Stopwatch()
        with sw("render"):
            obs = {c: image_to_rgb(p.Eval(context)) for c, p in self._cams.items()}
        obs["state"] = np.asarray(self._state.Eval(context), dtype=np.float32)
        obs["instruction"] = context.get_abstract_parameter(self._instruction).get_value()
        obs["time"] = float(context.get_time())
        with sw("pre_encode"):
            cache = self._prm.pre_encode(obs)
        output.set_value(PrmHandle(prm=self._prm, cache=cache, tick=tick_index(context.get_time(), self._dt),
                                   timings=sw.seconds))
