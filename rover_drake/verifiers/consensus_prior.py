"""A PRM ranked under a consensus prior: its reward minus a Gaussian penalty on the distance to the tick's
proposals' mean pose.

    prm = ConsensusPrior(RoVerPrm.from_pretrained(folder), weight=1.0)
    # reward'(a) = reward(a) - weight * |pose(a) - m|^2 / (2 tau^2),  m = mean pose of the tick's N proposals

Why: at expert states the mean m of the Diffusion Policy's proposals locates the expert's action better than the
shipped PRM's own estimate does, while at the DP's own states the
PRM ranks far better than m. Read as a product of experts, the PRM is a likelihood and the policy's proposals a
prior around m; for a PRM of reward form "estimate", -|a - e|^2 / (2 tau^2) + head, the product's centre is the
precision-weighted blend (e + weight * m) / (1 + weight). tau is the PRM's own learned scale (reward form
"estimate"), else its training sigma_base, so that `weight` = 1 gives the prior the PRM's own precision.

It wraps any object with the PRM interface (`pre_encode(obs) -> cache`, `score(cache, actions) -> (rewards,
directions)`, an optional `condition(cache, proposals)`): `condition`, which `rover_select` calls once per tick with
the proposals as scored, records m beside the wrapped PRM's own (conditioned) cache. Only the rewards change: the
directions are the PRM's, so direction-guided expansion is as without the prior, and `weight` = 0 is the PRM.

A weight per pose dimension ([6], `dx .. drz`) gives each dimension its own blend: where the PRM's estimate
carries little beside m (at expert states, most dimensions) the prior is strong, where it carries more it is weak.
`fit_prior_weights` fits them by least squares from ticks with the PRM's estimate, m and the expert's action, and
a prior file (`rover-drake fit-consensus-prior`, JSON) holds one such vector per task:

    {"kind": "rover-drake consensus prior", "weights": {"pick_place": [6 floats], ...}, ...}
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from rover_drake.interfaces import POSE_DIM
from rover_drake.verifiers.reference import proposal_mean


PRIOR_FILE_KIND = "rover-drake consensus prior"
# A fitted blend weight w (the share of the PRM's estimate in the prior's centre) of 0 would be an infinite
# prior weight; weights stop at this, where the PRM's part of the centre is 0.1%.
MAX_PRIOR_WEIGHT = 1000.0


def check_prior_weight(weight: Any, name: str = "consensus_prior") -> float:
    """`weight` as a float if it is a finite number >= 0 (not a bool), else a ValueError naming `name`."""
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) \
            or not (math.isfinite(weight) and weight >= 0):
        raise ValueError(f"{name} must be a finite weight >= 0, got {weight!r}")
    return float(weight)


def check_prior_weights(weight: Any, name: str = "consensus_prior") -> float | np.ndarray:
    """A scalar weight (float) or one per pose dimension (float64 [6]), each finite and >= 0; else a ValueError."""
    if isinstance(weight, (int, float)) and not isinstance(weight, bool):
        return check_prior_weight(weight, name)
    try:
        w = np.asarray(weight, dtype=np.float64)
    except (TypeError, ValueError):
        w = np.full(0, np.nan)
    if w.shape != (POSE_DIM,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"{name} must be a finite weight >= 0 or {POSE_DIM} of them (one per pose dimension "
                         f"dx, dy, dz, drx, dry, drz), got {weight!r}")
    return w


def fit_prior_weights(estimates: Any, means: Any, experts: Any) -> dict[str, list[float]]:
    """Per pose dimension, the prior weight under which the blended centre best predicts the expert.

    estimates, means, experts: [T, 6] (the PRM's expert-pose estimate e, the proposals' mean m, the expert's
    action) at T ticks. The least-squares w in (expert - m) = w (e - m), clipped to [0, 1], is the share of e in the
    centre (e + weight m) / (1 + weight), so weight = (1 - w) / w, capped at MAX_PRIOR_WEIGHT. Returns
    {"weights": [6], "blend": [6] (w), "rms_mean": [6], "rms_estimate": [6]}.
    """
    e, m, a = (np.asarray(x, dtype=np.float64) for x in (estimates, means, experts))
    if not (e.ndim == 2 and e.shape[1] == POSE_DIM and e.shape == m.shape == a.shape and len(e) >= 2):
        raise ValueError(f"estimates, means and experts must be [T >= 2, {POSE_DIM}] arrays of one shape, got "
                         f"{e.shape}, {m.shape}, {a.shape}")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(m)) and np.all(np.isfinite(a))):
        raise ValueError("estimates, means and experts must be finite")
    x, y = e - m, a - m
    xx = (x * x).sum(0)
    blend = np.clip(np.divide((x * y).sum(0), xx, out=np.zeros(POSE_DIM), where=xx > 0), 0.0, 1.0)
    weights = np.minimum((1.0 - blend) / np.maximum(blend, 1e-300), MAX_PRIOR_WEIGHT)
    return {"weights": weights.tolist(), "blend": blend.tolist(),
            "rms_mean": np.sqrt((y * y).mean(0)).tolist(), "rms_estimate": np.sqrt(((a - e) ** 2).mean(0)).tolist()}


def write_prior_file(path: str | Path, weights: Mapping[str, Any], **facts: Any) -> Path:
    """A prior file: `weights` task -> [6] weights (checked), `facts` (what it was fitted on) beside them."""
    body = {"kind": PRIOR_FILE_KIND,
            "weights": {t: check_prior_weights(w, f"the weights of {t}").tolist() for t, w in weights.items()},
            **facts}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(body, indent=1) + "\n")
    return path


def read_prior_file(path: str | Path, task: str) -> np.ndarray:
    """The [6] weights of `task` in a prior file, or a ValueError / FileNotFoundError naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no consensus prior file at {path}: expected a JSON file written by "
                                "`rover-drake fit-consensus-prior`")
    try:
        body = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON ({exc}); expected a file written by `rover-drake "
                         "fit-consensus-prior`") from exc
    if not isinstance(body, dict) or body.get("kind") != PRIOR_FILE_KIND or not isinstance(body.get("weights"), dict):
        raise ValueError(f"{path} is not a consensus prior file: expected {{\"kind\": \"{PRIOR_FILE_KIND}\", "
                         "\"weights\": {task: [6 floats]}}")
    if task not in body["weights"]:
        raise ValueError(f"{path} has no weights for task {task!r}; it has {sorted(body['weights'])}")
    return check_prior_weights(body["weights"][task], f"{path}'s weights of {task}")


def check_prior_spec(spec: Any, name: str = "consensus_prior") -> float | str:
    """A consensus prior as the settings take it: a weight (float >= 0) or the path of a prior file (str)."""
    if isinstance(spec, (str, Path)):
        if not Path(spec).is_file():
            raise ValueError(f"{name} {str(spec)!r} is neither a weight nor an existing prior file (JSON from "
                             "`rover-drake fit-consensus-prior`)")
        return str(spec)
    return check_prior_weight(spec, name)


def prior_arg(text: str) -> float | str:
    """argparse type of `--consensus-prior W|FILE`: a number is a weight, anything else a prior file's path."""
    try:
        return float(text)
    except ValueError:
        return text


def prior_is_on(spec: float | str) -> bool:
    return isinstance(spec, str) or spec > 0


def resolve_prior(spec: float | str, task: str) -> float | np.ndarray:
    """The weight(s) a prior spec gives `task`: the float itself, or the task's [6] weights in the file."""
    return read_prior_file(spec, task) if isinstance(spec, str) else check_prior_weight(spec)


class ConsensusPrior:
    """A PRM whose rewards carry a consensus prior of `weight` (>= 0, in units of the PRM's own precision): one
    weight, or one per pose dimension."""

    def __init__(self, prm: Any, weight: float | Any) -> None:
        self.prm, self.weight = prm, check_prior_weights(weight, "the consensus prior's weight")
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
        return (cond(inner, proposals) if cond is not None else inner), proposal_mean(p)

    def score(self, cache: tuple[Any, Any], actions: Any) -> tuple[np.ndarray, Any]:
        inner, mean = cache
        if mean is None:
            raise ValueError("ConsensusPrior.score needs the tick's proposals first: call condition(cache, "
                             "proposals) (rover_select does, through its condition argument)")
        rewards, directions = self.prm.score(inner, actions)
        a = np.asarray(actions, dtype=np.float64)[:, :POSE_DIM]
        penalty = (self.weight * (a - mean) ** 2).sum(axis=1) / (2.0 * self.tau ** 2)
        return np.asarray(rewards, dtype=np.float64) - penalty, directions
