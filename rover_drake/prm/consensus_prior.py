"""A PRM ranked under a consensus prior: its reward minus a Gaussian penalty on the distance to the tick's
proposals' mean pose.

    prm = ConsensusPrior(RoVerPrm.from_pretrained(folder), weight=1.0)
    # reward'(a) = reward(a) - weight * |pose(a) - m|^2 / (2 tau^2),  m = mean pose of the tick's N proposals

Why: at expert states the mean m of the Diffusion Policy's proposals locates the expert's action better than the
shipped PRM's own estimate does (`docs/results/prm_run17c/consensus_prior/`), while at the DP's own states the
PRM ranks far better than m. Read as a product of experts, the PRM is a likelihood and the policy's proposals a
prior around m; for a PRM of reward form "estimate", -|a - e|^2 / (2 tau^2) + head, the product's centre is the
precision-weighted blend (e + weight * m) / (1 + weight). tau is the PRM's own learned scale (reward form
"estimate"), else its training sigma_base, so that `weight` = 1 gives the prior the PRM's own precision.

It wraps any object with the PRM interface (`pre_encode(obs) -> cache`, `score(cache, actions) -> (rewards,
directions)`, an optional `condition(cache, proposals)`): `condition`, which `rover_select` calls once per tick with
the proposals as scored, records m beside the wrapped PRM's own (conditioned) cache. Only the rewards change: the
directions are the PRM's, so direction-guided expansion is as without the prior, and `weight` = 0 is the PRM.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rover_drake.interfaces import POSE_DIM


def check_prior_weight(weight: Any, name: str = "consensus_prior") -> float:
    """`weight` as a float if it is a finite number >= 0 (not a bool), else a ValueError naming `name`."""
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) \
            or not (math.isfinite(weight) and weight >= 0):
        raise ValueError(f"{name} must be a finite weight >= 0, got {weight!r}")
    return float(weight)


class ConsensusPrior:
    """A PRM whose rewards carry a consensus prior of `weight` (>= 0, in units of the PRM's own precision)."""

    def __init__(self, prm: Any, weight: float) -> None:
        self.prm, self.weight = prm, check_prior_weight(weight, "the consensus prior's weight")
        log_tau = getattr(prm, "estimate_log_tau", None)
        if log_tau is not None:
            self.tau = float(math.exp(float(log_tau.detach())))
        else:
            self.tau = float(getattr(getattr(prm, "config", None), "sigma_base", 0.1))

    def __getattr__(self, name: str) -> Any:  # config, set_dtype, ...: the wrapped PRM's
        if name == "prm":
            raise AttributeError(name)
        return getattr(self.prm, name)

    def pre_encode(self, obs: Any, **kwargs: Any) -> tuple[Any, None]:
        return self.prm.pre_encode(obs, **kwargs), None

    def condition(self, cache: tuple[Any, Any], proposals: Any) -> tuple[Any, np.ndarray]:
        """(the wrapped PRM's cache conditioned on the proposals where it takes them, their mean pose [6])."""
        inner, _ = cache
        p = np.asarray(proposals, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < POSE_DIM or not np.all(np.isfinite(p[:, :POSE_DIM])):
            raise ValueError(f"proposals must be a finite [N >= 1, 7] array, got shape {p.shape}")
        cond = getattr(self.prm, "condition", None)
        return (cond(inner, proposals) if cond is not None else inner), p[:, :POSE_DIM].mean(axis=0)

    def score(self, cache: tuple[Any, Any], actions: Any) -> tuple[np.ndarray, Any]:
        inner, mean = cache
        if mean is None:
            raise ValueError("ConsensusPrior.score needs the tick's proposals first: call condition(cache, "
                             "proposals) (rover_select does, through its condition argument)")
        rewards, directions = self.prm.score(inner, actions)
        a = np.asarray(actions, dtype=np.float64)[:, :POSE_DIM]
        penalty = self.weight * ((a - mean) ** 2).sum(axis=1) / (2.0 * self.tau ** 2)
        return np.asarray(rewards, dtype=np.float64) - penalty, directions
