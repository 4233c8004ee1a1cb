"""Closed loop with one verifier's reward and a PRM's directions: does a nearly-right direction cost scenes even
when the choice is perfect (the oracle's reward), and does it help another PRM's reward?

    python research/prm_locator/hybrid_closed_loop.py --directions RUN/final [--reward PRM] -- \
        --policy dp --seeds val --episodes 15 --methods rover_dg --verifier oracle --expansion-sigma 0.1 \
        --workers 1 --out OUT

Everything after `--` goes to `rover-drake eval`, which must name `--verifier oracle` and `--workers 1` (the
episodes run in this process, where the oracle is swapped for the hybrid). The rows' `verifier` field names the
hybrid and the PRM folder; the eval's config.json still says "oracle".
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


class HybridVerifier:
    """The verifier protocol: rewards from one verifier (`OracleScorer`, or a PRM), directions from a PRM
    checkpoint, both read from this tick's observation."""

    def __init__(self, rewarder, prm) -> None:
        self.rewarder, self.prm = rewarder, prm

    def pre_encode(self, obs):
        return self.rewarder.pre_encode(obs), self.prm.pre_encode(obs)

    def condition(self, cache, proposals):
        reward_cache, prm_cache = cache
        condition = getattr(self.rewarder, "condition", None)
        if condition is not None:
            reward_cache = condition(reward_cache, proposals)
        return reward_cache, self.prm.condition(prm_cache, proposals)

    def score(self, cache, actions):
        reward_cache, prm_cache = cache
        rewards, _ = self.rewarder.score(reward_cache, np.asarray(actions, dtype=np.float32))
        _, directions = self.prm.score(prm_cache, actions)
        return np.asarray(rewards, dtype=np.float64), np.asarray(directions, dtype=np.float64)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--directions", required=True, help="the PRM checkpoint folder whose directions steer the cone")
    ap.add_argument("--reward", default="oracle", help='"oracle" (default) or a PRM checkpoint folder')
    args, rest = ap.parse_known_args()
    rest = [a for a in rest if a != "--"]
    flags = dict(zip(rest, rest[1:]))  # each flag with the word after it
    if flags.get("--verifier") != "oracle" or flags.get("--workers") != "1":
        raise SystemExit("pass `--verifier oracle --workers 1` to the eval (the swap happens in this process)")

    import torch

    from rover_drake import cli
    from rover_drake.verifiers import factory

    torch.set_num_threads(1)
    original = factory.load_verifier
    prm, _ = original(args.directions, kinds=("prm",))
    rewarder = None if args.reward == "oracle" else original(args.reward, kinds=("prm",))[0]

    def load_verifier(spec, *a, **kw):
        verifier, note = original(spec, *a, **kw)
        if spec == "oracle":
            what = "the oracle's reward" if rewarder is None else f"the reward of {args.reward}"
            return HybridVerifier(verifier if rewarder is None else rewarder, prm), \
                f"hybrid: {what}, the directions of {args.directions}"
        return verifier, note

    factory.load_verifier = load_verifier
    sys.exit(cli.main(["eval", *rest]))


if __name__ == "__main__":
    main()
