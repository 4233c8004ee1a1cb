"""PrmSystem: the process reward model's perception cache, computed once per control tick."""

from __future__ import annotations

import time
from typing import Any

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rover_drake.station.lifetime import weak_callback
from rover_drake.systems.clock import check_control_period, tick_index
from rover_drake.systems.values import PrmHandle
from rover_drake.verifiers.base import check_verifier


class PrmSystem(LeafSystem):
    """Wraps a verifier (`rover_drake.verifiers.base.Verifier`: `pre_encode(obs) -> cache`, `score(cache, actions)
    -> (rewards, dirs)`), the PRM or any other.

    Input port: `observation` (abstract dict, from ObservationSystem).
    Output port: `prm` (abstract `PrmHandle`): the PRM plus this tick's `pre_encode` result. Drake caches the output
    value, and it depends only on the observation and time, so `pre_encode` runs once per control tick however
    many candidates (and scoring calls) the selector makes; the tensors live in that cache entry, not in state. The
    output is computed only when pulled: a loop without RoVer never encodes.
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(self, prm: Any, control_period: float = 0.1, dtype: Any = None) -> None:
        """`dtype`: the PRM's scoring dtype ("auto", "fp32", "bf16"; set on the PRM with `set_dtype`, so the
        selector's `score` calls use it too). None keeps the PRM's own setting, which for `RoVerPrm` defaults to
        "auto": bf16 only where it is native (AVX512-BF16/AMX CPUs, CUDA), else fp32 (rover_drake/precision.py).
        """
        super().__init__()
        check_verifier(prm)
        if dtype is not None:
            if not callable(getattr(prm, "set_dtype", None)):
                raise ValueError(f"PrmSystem(dtype={dtype!r}): {type(prm).__name__} has no set_dtype()")
            prm.set_dtype(dtype)
        self._prm = prm
        self._dt = check_control_period(control_period)
        self._obs = self.DeclareAbstractInputPort("observation", AbstractValue.Make({}))
        self.DeclareAbstractOutputPort("prm", lambda: AbstractValue.Make(PrmHandle()), weak_callback(self._calc),
                                       prerequisites_of_calc={self._obs.ticket(), self.time_ticket()})

    @property
    def prm(self) -> Any:
        return self._prm

    def _calc(self, context, output) -> None:
        t0 = time.perf_counter()
        obs = self._obs.Eval(context)
        t1 = time.perf_counter()
        cache = self._prm.pre_encode(obs)
        output.set_value(PrmHandle(prm=self._prm, cache=cache, tick=tick_index(context.get_time(), self._dt),
                                   timings={"render": t1 - t0, "pre_encode": time.perf_counter() - t1}))
