"""Screening scorers (prototypes for cl.py, not library code).

Yardsticks read the scripted expert's action x (the privileged scene) and reward closeness to a target pose built
from x and the mean m of the tick's proposals; the PRM wrappers re-rank a PRM's candidates."""
import numpy as np
from rover_drake.verifiers.reference import expert_action, pose_distance

T, R = slice(0, 3), slice(3, 6)  # translation and rotation dims of the 6-D pose


def _mean_pose(proposals):
    return np.asarray(proposals, dtype=np.float64)[:, :6].mean(0)


def _condition(prm, cache, proposals):
    """A PRM's cache conditioned on the tick's proposals where it takes them."""
    cond = getattr(prm, "condition", None)
    return cond(cache, proposals) if cond is not None else cache


class TowardExpert:
    """reward = -|pose - target(x, m)|; here target = (1 - f) m + f x: f = 1 is the oracle, f = 0 consensus.
    Subclasses change `target` (and `observe`, what else they read from the tick's observation)."""
    def __init__(self, task, f):
        from rover_drake.tasks import get_task
        self.task, self.f = get_task(task), float(f)
    def observe(self, obs):
        return None
    def pre_encode(self, obs):
        return (expert_action(self.task, obs), self.observe(obs), None)
    def condition(self, cache, proposals):
        return (cache[0], cache[1], _mean_pose(proposals))
    def target(self, x, m, seen):
        return (1 - self.f) * m + self.f * x
    def score(self, cache, actions):
        ex, seen, m = cache
        t = self.target(np.clip(ex[:6], -1, 1), m, seen)
        return -pose_distance(actions, np.concatenate([t, [0.0]])), np.zeros((len(actions), 6))


DIMS = {"t": [0, 1, 2], "r": [3, 4, 5], "xy": [0, 1], "z": [2]}  # named groups of pose dims


class TowardExpertIn(TowardExpert):
    """TowardExpert in one group of DIMS only (translation "t", rotation "r", horizontal "xy", height "z"); m
    elsewhere."""
    def __init__(self, task, f, dims):
        super().__init__(task, f)
        self.mask = np.zeros(6); self.mask[DIMS[dims]] = 1.0
    def target(self, x, m, seen):
        return m + self.f * self.mask * (x - m)


class NoisyExpertTranslation(TowardExpert):
    """target = (x_t + n_k, m_r), zero-mean noise n_k ~ N(0, s^2 I). rho = 0: fresh noise at each selection (errors
    independent from tick to tick); rho > 0: AR(1) noise, n_k = rho n_(k-1) + sqrt(1 - rho^2) N(0, s^2 I), the same
    size but persisting. Seeded per episode."""
    def __init__(self, task, s, seed, rho=0.0):
        super().__init__(task, 1.0)
        self.s, self.rho, self.rng = float(s), float(rho), np.random.default_rng([int(seed), 7])
        self.n = self.rng.normal(0.0, self.s, 3)
    def target(self, x, m, seen):
        t = np.concatenate([x[T] + self.n, m[R]])
        self.n = self.rho * self.n + np.sqrt(1 - self.rho ** 2) * self.rng.normal(0.0, self.s, 3)
        return t


class FieldNoiseTranslation(TowardExpert):
    """target = (x_t + n(p), m_r), n(p) ~ N(0, s^2 I) a fixed function of the tool's position p: constant on cubes
    of `cell` metres, drawn per episode seed. Zero-mean, as fresh noise, but the same wherever the arm returns, as
    an error that depends on the state is."""
    def __init__(self, task, s, seed, cell=0.02):
        super().__init__(task, 1.0)
        self.s, self.seed, self.cell = float(s), int(seed), float(cell)
    def observe(self, obs):
        key = np.floor(np.asarray(obs["state"], dtype=np.float64)[:3] / self.cell).astype(np.int64)
        return np.random.default_rng([self.seed, 11, *(int(k) + 10_000 for k in key)]).normal(0.0, self.s, 3)
    def target(self, x, m, n):
        return np.concatenate([x[T] + n, m[R]])


class ShrunkExpertTranslation(TowardExpert):
    """target = (g x_t, m_r): the expert's translation scaled by g < 1, the same direction but slower; a verifier
    biased toward moving less. dims="xy": only the horizontal dims scaled, z at the expert's (the shrinkage that
    the PRM's estimate shows at RoVer's states)."""
    def __init__(self, task, g, dims="xyz"):
        super().__init__(task, 1.0)
        self.g = np.array([float(g) if d in dims else 1.0 for d in "xyz"])
    def target(self, x, m, seen):
        return np.concatenate([self.g * x[T], m[R]])


class RotationTowardExpert:
    """The PRM's reward less lam |rot(a) - (m_r + f (x_r - m_r))|^2, its directions for expansion. f = 0 is a
    rotation prior around m; f > 0 a yardstick hybrid: the PRM judges translation, a partly privileged rotation
    target the rest."""
    def __init__(self, prm, task, lam, f=0.5):
        from rover_drake.tasks import get_task
        self.prm, self.task, self.lam, self.f = prm, get_task(task), float(lam), float(f)
    def pre_encode(self, obs):
        return (self.prm.pre_encode(obs), expert_action(self.task, obs), None)
    def condition(self, cache, proposals):
        inner, ex, _ = cache
        return (_condition(self.prm, inner, proposals), ex, _mean_pose(proposals))
    def score(self, cache, actions):
        inner, ex, m = cache
        rewards, directions = self.prm.score(inner, actions)
        target = m[R] + self.f * (np.clip(ex[R], -1, 1) - m[R])
        a = np.asarray(actions, dtype=np.float64)[:, R]
        return np.asarray(rewards, dtype=np.float64) - self.lam * ((a - target) ** 2).sum(1), directions


class EstimateTranslation:
    """reward = -|pose - (e_t, m_r)|, e the PRM's expert-pose estimate (it beats m in translation and trails it in
    rotation at RoVer's states); the PRM's directions, for direction-guided expansion. dims="z": e in height
    only, m in every other dim (at RoVer's states e is shrunk in x, y and beats m in z only)."""
    def __init__(self, prm, dims="t"):
        self.prm = prm
        self.mask = np.zeros(6); self.mask[DIMS[dims]] = 1.0
    def pre_encode(self, obs):
        return (self.prm.pre_encode(obs), None)
    def condition(self, cache, proposals):
        return (_condition(self.prm, cache[0], proposals), _mean_pose(proposals))
    def score(self, cache, actions):
        inner, m = cache
        _, directions = self.prm.score(inner, actions)
        e = np.clip(np.asarray(inner.expert, dtype=np.float64).reshape(-1)[:6], -1, 1)
        return -pose_distance(actions, np.concatenate([m + self.mask * (e - m), [0.0]])), directions


class Ensemble:
    """Several PRMs as one: the mean of their rewards, the normalized mean of their directions."""
    def __init__(self, prms):
        self.prms = list(prms)
    def pre_encode(self, obs):
        return [p.pre_encode(obs) for p in self.prms]
    def condition(self, cache, proposals):
        return [_condition(p, c, proposals) for p, c in zip(self.prms, cache)]
    def score(self, cache, actions):
        out = [p.score(c, actions) for p, c in zip(self.prms, cache)]
        r = np.mean([np.asarray(o[0], dtype=np.float64) for o in out], axis=0)
        d = np.mean([np.asarray(o[1], dtype=np.float64) for o in out], axis=0)
        return r, d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def carry_refinement():
    """Prototype (world-frame chunks): the chosen candidate's offset from its parent proposal's first action is
    added to the later steps of the parent's chunk too, so a refinement acts on the whole chunk, not on one step.
    Patches RoVerSelector in this process."""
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


class ProgressXY:
    """reward = a_xy . u - lam |pose - m|^2: progress along a unit horizontal direction u inside a soft trust region
    around m (its continuous optimum is m + u / (2 lam)). Why: a distance reward to an uncertain target is best at
    the target's conditional mean, which shrinks as the target gets less certain (the PRM's estimate follows the
    expert's x, y with slope 0.2-0.3); a reward linear in the action does not shrink with its direction's
    magnitude. u from source "expert" (a yardstick that reads the scene), "m" (the proposals' own mean: no
    verifier) or "prm" (the PRM's expert-pose estimate e, clipped as the PRM scores it)."""
    def __init__(self, source, lam, task=None, prm=None):
        from rover_drake.tasks import get_task
        self.source, self.lam, self.prm = source, float(lam), prm
        self.task = get_task(task) if source == "expert" else None
    def pre_encode(self, obs):
        ex = expert_action(self.task, obs) if self.task is not None else None
        return (self.prm.pre_encode(obs) if self.prm is not None else None, ex, None)
    def condition(self, cache, proposals):
        inner, ex, _ = cache
        inner = _condition(self.prm, inner, proposals) if inner is not None else None
        return (inner, ex, _mean_pose(proposals))
    def direction(self, inner, ex, m):
        if self.source == "expert":
            v = np.clip(np.asarray(ex, dtype=np.float64)[:2], -1, 1)
        elif self.source == "m":
            v = m[:2]
        else:
            v = np.clip(np.asarray(inner.expert, dtype=np.float64).reshape(-1)[:2], -1, 1)
        return v / max(float(np.linalg.norm(v)), 1e-9)
    def score(self, cache, actions):
        inner, ex, m = cache
        a = np.asarray(actions, dtype=np.float64)[:, :6]
        r = a[:, :2] @ self.direction(inner, ex, m) - self.lam * ((a - m) ** 2).sum(1)
        d = self.prm.score(inner, actions)[1] if self.prm is not None else np.zeros((len(a), 6))
        return r, d


class DirectionLog(ProgressXY):
    """Chooses as consensus does (the candidate nearest m) and appends, at every selection, m, the PRM's estimate e
    and the expert's action x (6-D each) as one JSON line to `path`: the per-tick record behind the progress
    rules. Needs a PRM with an expert head."""
    def __init__(self, path, task, prm):
        super().__init__("expert", 0.0, task=task, prm=prm)
        self.path = path
    def score(self, cache, actions):
        import json
        inner, ex, m = cache
        e = np.asarray(inner.expert, dtype=np.float64).reshape(-1)[:6]
        with open(self.path, "a") as f:
            f.write(json.dumps({"m": m.tolist(), "e": e.tolist(), "x": np.asarray(ex, dtype=np.float64)[:6].tolist()}) + "\n")
        a = np.asarray(actions, dtype=np.float64)[:, :6]
        return -((a - m) ** 2).sum(1), self.prm.score(inner, actions)[1]


class MislocatedExpert(TowardExpertIn):
    """Halfway from m to the expert in x, y (as towardxy_0.5), with the expert computing its action from object
    positions seen through a perception error: the place, and the object while the gripper is open, offset by
    n ~ N(0, s^2 I2) metres, drawn once per episode and per point (a persistent mislocation, as a locator that
    misjudges a scene). How well must a verifier locate things to keep the halfway yardstick's gain?"""
    def __init__(self, task, s, seed, f=0.5):
        super().__init__(task, f, "xy")
        rng = np.random.default_rng([int(seed), 13])
        self.n = {"object": rng.normal(0.0, float(s), 2), "place": rng.normal(0.0, float(s), 2)}
    def offsets(self, obs):
        return self.n
    def pre_encode(self, obs):
        import dataclasses
        n = self.offsets(obs)
        priv = obs["privileged"]
        scene = priv["scene"]
        shift = {scene.target["place"]: n["place"]}
        if float(np.asarray(obs["state"])[7]) < 0.5:
            shift[scene.target["object"]] = n["object"]
        moved = lambda p, d: tuple(float(v) for v in (p[0] + d[0], p[1] + d[1], *p[2:]))
        objects = tuple(dataclasses.replace(o, position=moved(o.position, shift[o.name])) if o.name in shift else o
                        for o in scene.objects)
        seen = dict(priv["objects"])
        for name, d in shift.items():
            if name in seen:
                seen[name] = {**seen[name], "position": np.asarray(moved(seen[name]["position"], d))}
        scene2 = dataclasses.replace(scene, objects=objects)
        obs2 = {**obs, "privileged": {**priv, "objects": seen, "scene": scene2}}
        return (np.asarray(self.task.expert_action(scene2, obs2), dtype=np.float64).reshape(-1), None, None)


class LocatedExpert(MislocatedExpert):
    """MislocatedExpert whose offsets are a locator's errors at this tick: the expert's control law fed the points
    that `../verifier_locator/`'s locator sees (the gripper width and the rest still privileged): how good its
    localization is, apart from its learned head. `mislocation`: obs -> {"object": dxy, "place": dxy}."""
    def __init__(self, task, mislocation):
        super().__init__(task, 0.0, 0)
        self.offsets = mislocation
