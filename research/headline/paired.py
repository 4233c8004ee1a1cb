"""The headline run's paired comparisons: scenes won and lost, with a two-sided sign test.

    python research/headline/paired.py            # from the repository root; writes docs/results/headline/paired_rule.json

The learned verifier's rows (RoVer-DG, rover_random, and the base, consensus and oracle rows, which read no
verifier) are `docs/results/headline/results.jsonl`; the locator rule's RoVer-DG rows are
`docs/results/eval_dp_locator/results.jsonl`, on the same evaluation scenes.
"""

import json
from pathlib import Path

from rover_drake.stats import sign_test

RESULTS = Path("docs/results")


def outcomes(folder: str, method: str) -> dict:
    with open(RESULTS / folder / "results.jsonl") as f:
        return {(r["task"], r["condition"], r["seed"]): bool(r["success"])
                for r in map(json.loads, f) if r["method"] == method}


runs = {
    "base": outcomes("headline", "base"),
    "consensus": outcomes("headline", "consensus"),
    "oracle": outcomes("headline", "oracle"),
    "rover_random (learned PRM)": outcomes("headline", "rover_random"),
    "rover_dg (learned PRM)": outcomes("headline", "rover_dg"),
    "rover_dg (locator rule)": outcomes("eval_dp_locator", "rover_dg"),
}
scenes = sorted(set.intersection(*(set(o) for o in runs.values())))
out = {"scenes": len(scenes), "success": {k: sum(v[s] for s in scenes) for k, v in runs.items()}, "paired": []}
for a in ("rover_dg (learned PRM)", "rover_random (learned PRM)"):
    for b in ("base", "consensus", "rover_dg (locator rule)", "rover_random (learned PRM)", "rover_dg (learned PRM)"):
        if a == b:
            continue
        wins = sum(runs[a][s] and not runs[b][s] for s in scenes)
        losses = sum(runs[b][s] and not runs[a][s] for s in scenes)
        out["paired"].append({"a": a, "b": b, "won": wins, "lost": losses, "p_two_sided": sign_test(wins, losses)})
        print(f"{a:28s} against {b:28s} won {wins:3d} lost {losses:3d}  p = {out['paired'][-1]['p_two_sided']:.2g}")
(RESULTS / "headline" / "paired_rule.json").write_text(json.dumps(out, indent=1) + "\n")
