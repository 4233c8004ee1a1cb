"""Closed loop with one verifier's reward and a PRM's directions: does a nearly-right direction cost scenes even
when the choice is perfect (the oracle's reward), and does it help another PRM's reward? Given several PRMs,
`--reward` averages their rewards and `--directions` their unit directions: an ensemble over training seeds.
`--direction-dims` keeps only some pose dimensions of the direction (0-5: x, y, z and the rotation vector), so
that a cone can follow the part of a direction that is right and leave the rest to its spread.

    python research/prm_locator/hybrid_closed_loop.py --directions RUN/final [RUN2/final] [--reward PRM [PRM2]] \
        [--direction-dims 0 1] -- \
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
    """The verifier protocol: the mean reward of some verifiers (`OracleScorer`, or PRMs) and the normalised mean
    of some PRMs' unit directions, all read from this tick's observation. A PRM in both lists scores once."""

    def __init__(self, members: dict, reward_from: list[str], directions_from: list[str],
                 direction_dims: list[int] | None = None) -> None:
        self.members, self.reward_from, self.directions_from = members, reward_from, directions_from
        self.direction_dims = direction_dims

    def pre_encode(self, obs):
        return {name: m.pre_encode(obs) for name, m in self.members.items()}

    def condition(self, cache, proposals):
        out = {}
        for name, m in self.members.items():
            condition = getattr(m, "condition", None)
            out[name] = cache[name] if condition is None else condition(cache[name], proposals)
        return out

    def score(self, cache, actions):
        actions = np.asarray(actions, dtype=np.float32)
        scored = {}
        for name, m in self.members.items():
            r, d = m.score(cache[name], actions)
            scored[name] = np.asarray(r, dtype=np.float64), np.asarray(d, dtype=np.float64)
        rewards = np.mean([scored[n][0] for n in self.reward_from], axis=0)
        units = [d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
                 for d in (scored[n][1] for n in self.directions_from)]
        mean = np.mean(units, axis=0)
        if self.direction_dims is not None:
            kept = np.zeros_like(mean)
            kept[..., self.direction_dims] = mean[..., self.direction_dims]
            norm = np.linalg.norm(kept, axis=-1, keepdims=True)
            # a row with nothing left in the kept dimensions gets no direction (the cone falls back to noise)
            mean = np.where(norm > 1e-6, kept / np.maximum(norm, 1e-12), 0.0)
        return rewards, mean


def eval_with_oracle_as(rest: list[str], wrap) -> None:
    """Runs `rover-drake eval` with the words `rest` (after `--`), the verifier `oracle` replaced in this process by
    `wrap(oracle) -> (verifier, note)`; the eval must name `--verifier oracle --workers 1`."""
    rest = [a for a in rest if a != "--"]
    flags = dict(zip(rest, rest[1:]))  # each flag with the word after it
    if flags.get("--verifier") != "oracle" or flags.get("--workers") != "1":
        raise SystemExit("pass `--verifier oracle --workers 1` to the eval (the swap happens in this process)")
    from rover_drake import cli
    from rover_drake.verifiers import factory

    original = factory.load_verifier

    def load_verifier(spec, *a, **kw):
        verifier, note = original(spec, *a, **kw)
        return wrap(verifier) if spec == "oracle" else (verifier, note)

    factory.load_verifier = load_verifier
    sys.exit(cli.main(["eval", *rest]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--directions", nargs="+", required=True,
                    help='PRM checkpoint folders (or "oracle") whose directions, averaged, steer the cone')
    ap.add_argument("--direction-dims", nargs="+", type=int, default=None,
                    help="keep only these pose dimensions of the direction (0-5), renormalised")
    ap.add_argument("--reward", nargs="+", default=["oracle"],
                    help='"oracle" (default) or PRM checkpoint folders whose rewards are averaged')
    args, rest = ap.parse_known_args()
    if "oracle" in args.reward and len(args.reward) > 1:
        raise SystemExit('--reward is "oracle" alone or PRM folders')

    import torch

    from rover_drake.verifiers import factory

    torch.set_num_threads(1)
    prms = {f: factory.load_verifier(f, kinds=("prm",))[0]
            for f in dict.fromkeys(args.directions + args.reward) if f != "oracle"}
    if args.direction_dims is not None and not set(args.direction_dims) <= set(range(6)):
        raise SystemExit(f"--direction-dims are pose dimensions 0-5, got {args.direction_dims}")

    def wrap(oracle):
        uses_oracle = "oracle" in args.reward + args.directions
        members = dict(prms, oracle=oracle) if uses_oracle else prms
        what = "the oracle's reward" if args.reward == ["oracle"] else f"the mean reward of {' '.join(args.reward)}"
        dims = "" if args.direction_dims is None else f" in dimensions {args.direction_dims}"
        return HybridVerifier(members, args.reward, args.directions, args.direction_dims), \
            f"hybrid: {what}, the directions of {' '.join(args.directions)}{dims}"

    eval_with_oracle_as(rest, wrap)


if __name__ == "__main__":
    main()
