"""Closed loop with the oracle's reward and the oracle's direction turned by a fixed angle: how accurate must a
direction be for a given cone step to pay?

    python research/prm_locator/direction_error_closed_loop.py --error-deg 15 -- \
        --policy dp --seeds val --episodes 15 --methods rover_dg --verifier oracle --expansion-sigma 0.3 \
        --workers 1 --out OUT

Each direction the oracle gives (the unit way from a candidate to the expert's action) is replaced by
cos(e) u + sin(e) p, with p a random unit vector orthogonal to u: exactly e degrees off, in a random plane. The
turns come from one generator seeded by `--seed`, in episode order (one worker, in this process). Everything
after `--` goes to `rover-drake eval`, which must name `--verifier oracle` and `--workers 1`.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


class TurnedDirections:
    """The verifier protocol around `OracleScorer`: its reward, its direction turned by `error_deg`."""

    def __init__(self, oracle, error_deg: float, seed: int) -> None:
        self.oracle, self.error = oracle, math.radians(error_deg)
        self.rng = np.random.default_rng(seed)

    def pre_encode(self, obs):
        return self.oracle.pre_encode(obs)

    def score(self, cache, actions):
        rewards, u = self.oracle.score(cache, actions)
        u = np.asarray(u, dtype=np.float64)
        v = self.rng.standard_normal(u.shape)
        p = v - np.sum(v * u, axis=1, keepdims=True) * u
        p /= np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
        turned = math.cos(self.error) * u + math.sin(self.error) * p
        zero = np.linalg.norm(u, axis=1) < 0.5  # already at the expert: no direction to turn
        turned[zero] = 0.0
        return rewards, turned


def main() -> None:
    from hybrid_closed_loop import eval_with_oracle_as  # this folder's; the script's own folder is on sys.path

    ap = argparse.ArgumentParser()
    ap.add_argument("--error-deg", type=float, required=True, help="angle between the given and the true direction")
    ap.add_argument("--seed", type=int, default=0)
    args, rest = ap.parse_known_args()
    eval_with_oracle_as(rest, lambda oracle: (
        TurnedDirections(oracle, args.error_deg, args.seed),
        f"the oracle's reward, its direction turned by {args.error_deg:g} degrees"))


if __name__ == "__main__":
    main()
