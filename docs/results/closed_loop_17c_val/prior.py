"""Prototype: the PRM's reward plus a Gaussian consensus prior centred on the tick's proposals' mean pose."""
import numpy as np
POSE = 6

class ConsensusPrior:
    def __init__(self, prm, weight: float):
        self.prm, self.weight = prm, float(weight)
        self.tau = float(np.exp(prm.estimate_log_tau.detach().item())) if getattr(prm, "estimate_log_tau", None) is not None else float(prm.config.sigma_base)
    def __getattr__(self, name):
        return getattr(self.prm, name)
    def pre_encode(self, obs, **kw):
        return (self.prm.pre_encode(obs, **kw), None)
    def condition(self, cache, proposals):
        inner, _ = cache
        cond = getattr(self.prm, "condition", None)
        if cond is not None:
            inner = cond(inner, proposals)
        p = np.asarray(proposals, dtype=np.float64)
        return (inner, p[:, :POSE].mean(axis=0))
    def score(self, cache, actions):
        inner, m = cache
        r, d = self.prm.score(inner, actions)
        if m is None:
            raise ValueError("ConsensusPrior.score needs a cache conditioned on the proposals")
        a = np.asarray(actions, dtype=np.float64)[:, :POSE]
        prior = self.weight * ((a - m) ** 2).sum(1) / (2 * self.tau ** 2)
        return np.asarray(r, dtype=np.float64) - prior, d
