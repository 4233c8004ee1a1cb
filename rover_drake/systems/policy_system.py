"""PolicySystem: a base policy as a Drake system that outputs N proposals per control tick."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.policies.base import as_chunks, check_policy
from rover_drake.systems.common import (
    Proposals,
    Stopwatch,
    check_control_period,
    check_seed,
    image_to_rgb,
    tick_index,
    tick_rng,
)

STATE_DIM = 8
CAMERAS = ("overhead", "wrist")


def default_privileged(value: Any, scene: Any) -> dict:
    """The privileged dict handed to scripted experts: whatever the `privileged` input carries (a dict, e.g. from
    PrivilegedObservation, which includes the scene), plus this system's own `scene` parameter when it is set."""
    out = dict(value) if isinstance(value, dict) else {"body_poses": value}
    if scene is not None:
        out["scene"] = scene
    return out


class PolicySystem(LeafSystem):
    """Queries a base policy for N proposals from the tick's observation.

    Input ports: `overhead`, `wrist` (ImageRgba8U), `state` (vector 8) and, when `privileged=True`, `privileged`
    (any abstract value; scripted experts only: PrivilegedObservation's dict of object states and the scene).
    Output port: `proposals` (abstract `Proposals`, actions [N, T, 7] in the policy's frame).
    Parameters (in the Context, so one diagram serves many episodes): `instruction` (str), `scene` (the task scene,
    for scripted policies) and the seed. The policy's randomness comes from a generator seeded with
    (seed, tick index), so the output is a pure function of the Context: no episode state lives in `self`.
    The output is computed only when pulled, i.e. once per tick by the selector.
    """

    def __init__(
        self,
        policy: Any,
        num_proposals: int = 8,
        control_period: float = 0.1,
        seed: int = 0,
        privileged: bool | None = None,
        privileged_fn: Callable[[Any, Any], dict] = default_privileged,
    ) -> None:
        super().__init__()
        check_policy(policy)
        if int(num_proposals) != num_proposals or num_proposals < 1:
            raise ValueError(f"num_proposals must be an integer >= 1, got {num_proposals!r}")
        self._policy = policy
        self._n = int(num_proposals)
        self._dt = check_control_period(control_period)
        self._privileged_fn = privileged_fn
        if privileged is None:  # scripted policies read the scene and object poses
            privileged = hasattr(policy, "expert")
        self._cams = {c: self.DeclareAbstractInputPort(c, AbstractValue.Make(ImageRgba8U())) for c in CAMERAS}
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        self._priv = self.DeclareAbstractInputPort("privileged", AbstractValue.Make(None)) if privileged else None
        self._instruction = self.DeclareAbstractParameter(AbstractValue.Make(""))
        self._scene = self.DeclareAbstractParameter(AbstractValue.Make(None))
        self._seed = self.DeclareNumericParameter(BasicVector([float(check_seed(seed))]))
        self.DeclareAbstractOutputPort("proposals", lambda: AbstractValue.Make(Proposals(np.zeros((0, 1, 7)))),
                                       self._calc)

    # ---- per-episode settings, stored in the Context ----
    def set_instruction(self, context, instruction: str) -> None:
        if not isinstance(instruction, str):
            raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
        context.get_mutable_abstract_parameter(self._instruction).set_value(instruction)

    def set_scene(self, context, scene: Any) -> None:
        context.get_mutable_abstract_parameter(self._scene).set_value(scene)

    def set_seed(self, context, seed: int) -> None:
        context.get_mutable_numeric_parameter(self._seed).SetAtIndex(0, float(check_seed(seed)))

    @property
    def policy(self) -> Any:
        return self._policy

    @property
    def num_proposals(self) -> int:
        return self._n

    def observation(self, context) -> tuple[dict, dict]:
        """The observation dict (docs/interfaces.md) at this context, and the seconds spent rendering."""
        sw = Stopwatch()
        with sw("render"):
            images = {c: image_to_rgb(p.Eval(context)) for c, p in self._cams.items()}
        state = np.asarray(self._state.Eval(context), dtype=np.float32)
        obs = {**images, "state": state,
               "instruction": context.get_abstract_parameter(self._instruction).get_value(),
               "time": float(context.get_time())}
        if self._priv is not None:
            scene = context.get_abstract_parameter(self._scene).get_value()
            value = self._priv.Eval(context) if self._priv.HasValue(context) else None
            obs["privileged"] = self._privileged_fn(value, scene)
        return obs, sw.seconds

    def _calc(self, context, output) -> None:
        obs, timings = self.observation(context)
        tick = tick_index(context.get_time(), self._dt)
        seed = int(context.get_numeric_parameter(self._seed).GetAtIndex(0))
        sw = Stopwatch()
        with sw("policy"):
            raw = self._policy.predict_action(obs, self._n, tick_rng(seed, tick, 0))
        actions = as_chunks(raw, self._n, int(self._policy.chunk_length))
        output.set_value(Proposals(actions=actions, frame=self._policy.frame,
                                   chunk_length=int(self._policy.chunk_length), tick=tick, obs=obs,
                                   timings={**timings, **sw.seconds}))
