"""Test doubles for the RoVer systems: a tiny station, policies and PRMs whose behaviour the tests know exactly."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.systems import ObservationSystem, PolicySystem, PrmSystem, RoVerSelector
from rover_drake.tts import TtsConfig


class FakeStation(LeafSystem):
    """A point end effector: at each 10 Hz tick it reads `right.action` and moves by 0.02 m * action[:3].

    Like the real station, the action read at tick t takes effect at t. `log` records (time, action) per tick.
    """

    def __init__(self, dt=0.1, image_size=8, rpy=(0.0, 0.0, 0.0), inner_period=None):
        super().__init__()
        self.log = []
        self.inner_log = []
        self._act = self.DeclareVectorInputPort("right.action", 7)
        x0 = np.array([0.5, 0.0, 0.3, *rpy, 1.0, 0.0])
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._step)
        if inner_period is not None:
            # Like the station's diff IK / plant: a faster event that reads the action and moves the state; its
            # times k * inner_period land a few ulps away from the ticks' k * dt.
            self.DeclarePeriodicDiscreteUpdateEvent(inner_period, 0.0, self._inner)
        self.DeclareStateOutputPort("right.state", self._x)
        self.render_calls = 0
        for name in ("overhead", "wrist"):
            self.DeclareAbstractOutputPort(f"{name}.rgb_image", lambda: AbstractValue.Make(ImageRgba8U(1, 1)),
                                           lambda c, o, n=name: self._render(c, o, n),
                                           prerequisites_of_calc={self.xd_ticket()})
        self.image_size = image_size
        self.DeclareAbstractOutputPort("body_poses", lambda: AbstractValue.Make({}), self._poses,
                                       prerequisites_of_calc={self.xd_ticket()})

    def _render(self, context, output, name):
        self.render_calls += 1
        img = ImageRgba8U(self.image_size, self.image_size)
        x = context.get_discrete_state(self._x).get_value()
        img.mutable_data[:] = np.uint8(int(abs(x[0]) * 100) % 255)
        output.set_value(img)

    def _poses(self, context, output):
        output.set_value({"ee": context.get_discrete_state(self._x).get_value()[:3].copy()})

    def _inner(self, context, discrete_state):
        a = np.asarray(self._act.Eval(context), dtype=float)
        self.inner_log.append((context.get_time(), a.copy()))
        x = context.get_discrete_state(self._x).get_value().copy()
        x[2] += 1e-5  # a drift, so the observation changes between inner steps
        discrete_state.get_mutable_vector(self._x).SetFromVector(x)

    def _step(self, context, discrete_state):
        a = np.asarray(self._act.Eval(context), dtype=float)
        assert np.all(np.isfinite(a)), "a non-finite action reached the robot"
        self.log.append((context.get_time(), a.copy()))
        x = context.get_discrete_state(self._x).get_value().copy()
        x[:3] += 0.02 * np.clip(a[:3], -1, 1)
        x[6:8] = [0.0, 1.0] if a[6] >= 0 else [1.0, 0.0]
        discrete_state.get_mutable_vector(self._x).SetFromVector(x)


class TargetPolicy:
    """World-frame proposals toward a fixed point with Gaussian pose noise; logs every returned array."""

    frame = "world"

    def __init__(self, target=(0.6, 0.1, 0.35), sigma=0.3, chunk_length=1, nan_rows=0, shape=None):
        self.target = np.asarray(target, dtype=float)
        self.sigma = sigma
        self.chunk_length = chunk_length
        self.nan_rows = nan_rows
        self.shape = shape
        self.calls = []

    def expert(self, obs):
        a = np.zeros(7)
        a[:3] = np.clip((self.target - obs["state"][:3]) / 0.02, -1, 1)
        a[6] = 1.0 if obs["time"] >= 0.3 else -1.0
        return a

    def predict_action(self, obs, n, rng):
        if self.shape is not None:
            return np.zeros(self.shape)
        T = self.chunk_length
        a = np.repeat(self.expert(obs)[None, None], n, 0).repeat(T, 1)
        a[..., :6] += rng.normal(0, self.sigma, size=(n, T, 6))
        a[: self.nan_rows] = np.nan
        out = a[:, 0] if T == 1 else a
        self.calls.append((obs["time"], out.copy(), self.expert(obs)))
        return out


class OraclePrm:
    """reward -||a - a*||, direction (a* - a)/||a* - a|| on the pose, a* = the TargetPolicy expert; counts calls."""

    def __init__(self, policy, nan_scores=False, refuse_nan=False):
        self.policy = policy
        self.nan_scores = nan_scores
        self.refuse_nan = refuse_nan  # raise FloatingPointError instead of returning NaN, as RoVerPrm does
        self.pre_encode_calls = 0
        self.score_batches = []
        self.scored = []  # every batch of candidates scored, [n, 7] each, in call order

    def pre_encode(self, obs):
        self.pre_encode_calls += 1
        assert obs["overhead"].shape[2] == 3 and obs["state"].shape == (8,)
        return {"a_star": self.policy.expert(obs)}

    def score(self, cache, actions):
        actions = np.asarray(actions, dtype=float)
        self.score_batches.append(len(actions))
        self.scored.append(actions.copy())
        diff = cache["a_star"][None, :6] - actions[:, :6]
        n = np.linalg.norm(diff, axis=1)
        r = -n
        if self.nan_scores:
            if self.refuse_nan:
                raise FloatingPointError("PRM produced NaN/inf scores")
            r = np.full_like(r, np.nan)
        return r, diff / np.maximum(n, 1e-12)[:, None]


def build(policy, prm=None, N=8, M=24, mode="dg", seed=0, rpy=(0.0, 0.0, 0.0), inner_period=None, selector_n=None,
          chunk_score_steps=1, selects_in=True, **sel_kwargs):
    """The RoVer loop around the fake station; returns (diagram, station, policy_sys, prm_sys, selector).
    `selector_n` gives the selector's TtsConfig another N than the PolicySystem draws (a mis-wired loop).
    `selects_in`: wire the selector's `selects_in` to a history policy's, as `systems.loop` does (True), leave it
    unconnected (False), or feed this constant instead (a float)."""
    b = DiagramBuilder()
    st = b.AddNamedSystem("station", FakeStation(rpy=rpy, inner_period=inner_period))
    obs = b.AddNamedSystem("observation", ObservationSystem())
    pol = b.AddNamedSystem("policy", PolicySystem(policy, num_proposals=N, seed=seed))
    config = TtsConfig(num_proposals=selector_n or N, num_expansions=M, mode=mode, chunk_score_steps=chunk_score_steps)
    sel = b.AddNamedSystem("selector", RoVerSelector(config, seed=seed, **sel_kwargs))
    for cam in ("overhead", "wrist"):
        b.Connect(st.GetOutputPort(f"{cam}.rgb_image"), obs.GetInputPort(cam))
    b.Connect(st.GetOutputPort("right.state"), obs.GetInputPort("state"))
    b.Connect(obs.GetOutputPort("observation"), pol.GetInputPort("observation"))
    b.Connect(st.GetOutputPort("right.state"), sel.GetInputPort("state"))
    b.Connect(pol.GetOutputPort("proposals"), sel.GetInputPort("proposals"))
    if pol.HasInputPort("selects_in") and selects_in is not False:
        if selects_in is True:
            b.Connect(sel.GetOutputPort("selects_in"), pol.GetInputPort("selects_in"))
        else:
            from pydrake.systems.primitives import ConstantVectorSource

            const = b.AddNamedSystem("selects_in", ConstantVectorSource([float(selects_in)]))
            b.Connect(const.get_output_port(), pol.GetInputPort("selects_in"))
    prm_sys = None
    if prm is not None:
        prm_sys = b.AddNamedSystem("prm", PrmSystem(prm))
        b.Connect(obs.GetOutputPort("observation"), prm_sys.GetInputPort("observation"))
        b.Connect(prm_sys.GetOutputPort("prm"), sel.GetInputPort("prm"))
    b.Connect(sel.GetOutputPort("action"), st.GetInputPort("right.action"))
    return b.Build(), st, pol, prm_sys, sel


def simulate(diagram, t_final=0.95):
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(t_final)
    return sim
