"""Screening scorers: the candidate nearest a point between the proposals' mean and the expert's action."""
import numpy as np
from rover_drake.eval.selectors import expert_action, pose_distance

class TowardExpert:
    """reward = -|pose - ((1 - f) m + f expert)|: f = 1 is the oracle, f = 0 consensus."""
    def __init__(self, task, f):
        from rover_drake.tasks import get_task
        self.task, self.f = get_task(task), float(f)
    def pre_encode(self, obs):
        return (expert_action(self.task, obs), None)
    def condition(self, cache, proposals):
        return (cache[0], np.asarray(proposals, dtype=np.float64)[:, :6].mean(0))
    def score(self, cache, actions):
        ex, m = cache
        t = np.clip(ex[:6], -1, 1)
        target = np.concatenate([(1 - self.f) * m + self.f * t, [0.0]])
        return -pose_distance(actions, target), np.zeros((len(actions), 6))


class TowardExpertIn(TowardExpert):
    """TowardExpert in the translation ("t", pose dims 0-2) or rotation ("r", dims 3-5) dims only; m elsewhere."""
    def __init__(self, task, f, dims):
        super().__init__(task, f)
        self.mask = np.zeros(6); self.mask[{"t": slice(0, 3), "r": slice(3, 6)}[dims]] = 1.0
    def score(self, cache, actions):
        ex, m = cache
        t = m + self.f * self.mask * (np.clip(ex[:6], -1, 1) - m)
        return -pose_distance(actions, np.concatenate([t, [0.0]])), np.zeros((len(actions), 6))


def rotation_prior(prm, lam):
    """The PRM's reward minus lam * |rotation(a) - rotation(m)|^2 (pose dims 3-5 only; lam raw, not in tau units)."""
    from rover_drake.prm.consensus_prior import ConsensusPrior

    class _RotationPrior(ConsensusPrior):
        def score(self, cache, actions):
            inner, mean = cache
            rewards, directions = self.prm.score(inner, actions)
            a = np.asarray(actions, dtype=np.float64)[:, 3:6]
            return np.asarray(rewards, dtype=np.float64) - lam * ((a - mean[3:6]) ** 2).sum(axis=1), directions
    return _RotationPrior(prm, 1.0)


class EstimateTranslation:
    """reward = -|pose - target|, target = the PRM's expert-pose estimate in translation, the proposals' mean m in
    rotation (the estimate beats m in translation and trails it in rotation at RoVer's states); the PRM's
    directions, for direction-guided expansion."""
    def __init__(self, prm):
        self.prm = prm
    def pre_encode(self, obs):
        return (self.prm.pre_encode(obs), None)
    def condition(self, cache, proposals):
        inner = cache[0]
        cond = getattr(self.prm, "condition", None)
        inner = cond(inner, proposals) if cond is not None else inner
        return (inner, np.asarray(proposals, dtype=np.float64)[:, :6].mean(0))
    def score(self, cache, actions):
        inner, m = cache
        _, directions = self.prm.score(inner, actions)
        e = np.asarray(inner.expert, dtype=np.float64).reshape(-1)[:6]
        target = np.concatenate([np.clip(e[:3], -1, 1), m[3:6], [0.0]])
        return -pose_distance(actions, target), directions


def carry_refinement():
    """Prototype (world-frame chunks): the chosen candidate's offset from its parent proposal's first action is
    added to the later steps of the parent's chunk too, so a refinement acts on the whole chunk, not on one step."""
    from rover_drake.systems import rover_selector as rs
    if getattr(rs.RoVerSelector, "_carry", False):
        return
    orig = rs.RoVerSelector._select

    def _select(self, context, prev, k, arm):
        held = orig(self, context, prev, k, arm)
        d = held.diagnostics
        if held.chunk is not None and held.chunk_frame == "world" and d.chosen_parent >= 0:
            delta = np.asarray(held.action)[:6] - np.asarray(d.candidates)[d.chosen_parent][:6]
            held.chunk[1:, :6] += delta
        return held
    rs.RoVerSelector._select = _select
    rs.RoVerSelector._carry = True


class NoisyExpertTranslation(TowardExpert):
    """reward = -|pose - (x_t + n_k, m_r)|: the expert's translation plus zero-mean noise n_k ~ N(0, s^2 I), the
    proposals' mean rotation. rho = 0: fresh noise at each selection (errors independent from tick to tick); rho > 0:
    AR(1) noise, n_k = rho n_(k-1) + sqrt(1 - rho^2) N(0, s^2 I), the same size but persisting. Seeded per episode."""
    def __init__(self, task, s, seed, rho=0.0):
        super().__init__(task, 1.0)
        self.s, self.rho, self.rng = float(s), float(rho), np.random.default_rng([int(seed), 7])
        self.n = self.rng.normal(0.0, self.s, 3)
    def score(self, cache, actions):
        ex, m = cache
        t = np.concatenate([np.clip(ex[:3], -1, 1) + self.n, m[3:6], [0.0]])
        self.n = self.rho * self.n + np.sqrt(1 - self.rho ** 2) * self.rng.normal(0.0, self.s, 3)
        return -pose_distance(actions, t), np.zeros((len(actions), 6))


class RotationTowardExpert:
    """Yardstick hybrid: the PRM's reward less lam |rot(a) - (m_r + f (x_r - m_r))|^2, x the expert's action: the
    PRM judges translation, a partly privileged rotation target the rest; the PRM's directions for expansion."""
    def __init__(self, prm, task, lam, f=0.5):
        from rover_drake.tasks import get_task
        self.prm, self.task, self.lam, self.f = prm, get_task(task), float(lam), float(f)
    def pre_encode(self, obs):
        return (self.prm.pre_encode(obs), expert_action(self.task, obs), None)
    def condition(self, cache, proposals):
        inner, ex, _ = cache
        cond = getattr(self.prm, "condition", None)
        return (cond(inner, proposals) if cond is not None else inner, ex,
                np.asarray(proposals, dtype=np.float64)[:, :6].mean(0))
    def score(self, cache, actions):
        inner, ex, m = cache
        rewards, directions = self.prm.score(inner, actions)
        target = m[3:6] + self.f * (np.clip(ex[3:6], -1, 1) - m[3:6])
        a = np.asarray(actions, dtype=np.float64)[:, 3:6]
        return np.asarray(rewards, dtype=np.float64) - self.lam * ((a - target) ** 2).sum(1), directions


class Ensemble:
    """Several PRMs as one: the mean of their rewards, the normalized mean of their directions."""
    def __init__(self, prms):
        self.prms = list(prms)
    def pre_encode(self, obs):
        return [p.pre_encode(obs) for p in self.prms]
    def condition(self, cache, proposals):
        return [getattr(p, "condition")(c, proposals) if hasattr(p, "condition") else c
                for p, c in zip(self.prms, cache)]
    def score(self, cache, actions):
        out = [p.score(c, actions) for p, c in zip(self.prms, cache)]
        r = np.mean([np.asarray(o[0], dtype=np.float64) for o in out], axis=0)
        d = np.mean([np.asarray(o[1], dtype=np.float64) for o in out], axis=0)
        return r, d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


class FieldNoiseTranslation(TowardExpert):
    """reward = -|pose - (x_t + n(p), m_r)|, n(p) ~ N(0, s^2 I) a fixed function of the tool's position p: constant
    on cubes of `cell` metres, drawn per episode seed. Zero-mean, as fresh noise, but the same wherever the arm
    returns, as an error that depends on the state is."""
    def __init__(self, task, s, seed, cell=0.02):
        super().__init__(task, 1.0)
        self.s, self.seed, self.cell = float(s), int(seed), float(cell)
    def pre_encode(self, obs):
        key = np.floor(np.asarray(obs["state"], dtype=np.float64)[:3] / self.cell).astype(np.int64)
        n = np.random.default_rng([self.seed, 11, *(int(k) + 10_000 for k in key)]).normal(0.0, self.s, 3)
        return (expert_action(self.task, obs), n)
    def condition(self, cache, proposals):
        return (cache[0], cache[1], np.asarray(proposals, dtype=np.float64)[:, :6].mean(0))
    def score(self, cache, actions):
        ex, n, m = cache
        t = np.concatenate([np.clip(ex[:3], -1, 1) + n, m[3:6], [0.0]])
        return -pose_distance(actions, t), np.zeros((len(actions), 6))


class ShrunkExpertTranslation(TowardExpert):
    """reward = -|pose - (g x_t, m_r)|: the expert's translation scaled by g < 1, the same direction but slower; a
    verifier biased toward moving less."""
    def __init__(self, task, g):
        super().__init__(task, 1.0)
        self.g = float(g)
    def score(self, cache, actions):
        ex, m = cache
        t = np.concatenate([self.g * np.clip(ex[:3], -1, 1), m[3:6], [0.0]])
        return -pose_distance(actions, t), np.zeros((len(actions), 6))
