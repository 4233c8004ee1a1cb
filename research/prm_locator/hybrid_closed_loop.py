"""Closed loop with the oracle's reward and a PRM's directions: does a nearly-right direction cost scenes even when
the choice is perfect?

    python research/prm_locator/hybrid_closed_loop.py --directions RUN/final -- \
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


class OracleRewardPrmDirections:
    """The verifier protocol: rewards from `OracleScorer` (minus the distance to the scripted expert), directions
    from a PRM checkpoint, both read from this tick's observation."""

    def __init__(self, oracle, prm) -> None:
        self.oracle, self.prm = oracle, prm

    def pre_encode(self, obs):
        return self.oracle.pre_encode(obs), self.prm.pre_encode(obs)

    def condition(self, cache, proposals):
        expert, prm_cache = cache
        return expert, self.prm.condition(prm_cache, proposals)

    def score(self, cache, actions):
        expert, prm_cache = cache
        rewards, _ = self.oracle.score(expert, np.asarray(actions, dtype=np.float64))
        _, directions = self.prm.score(prm_cache, actions)
        return rewards, np.asarray(directions, dtype=np.float64)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--directions", required=True, help="the PRM checkpoint folder whose directions steer the cone")
    args, rest = ap.parse_known_args()
    rest = [a for a in rest if a != "--"]
    if "oracle" not in rest or rest[rest.index("--verifier") + 1] != "oracle" or "--workers" not in rest \
            or rest[rest.index("--workers") + 1] != "1":
        raise SystemExit("pass `--verifier oracle --workers 1` to the eval (the swap happens in this process)")

    import torch

    from rover_drake import cli
    from rover_drake.verifiers import factory

    torch.set_num_threads(1)
    original = factory.load_verifier
    prm, _ = original(args.directions, kinds=("prm",))

    def load_verifier(spec, *a, **kw):
        verifier, note = original(spec, *a, **kw)
        if spec == "oracle":
            return OracleRewardPrmDirections(verifier, prm), f"hybrid: the oracle's reward, the directions of {args.directions}"
        return verifier, note

    factory.load_verifier = load_verifier
    sys.exit(cli.main(["eval", *rest]))


if __name__ == "__main__":
    main()
