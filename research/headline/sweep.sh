#!/bin/bash
# The learned PRM's compute sweep (docs/results/headline_sweep/): RoVer-DG and rover_random with
# models/checkpoints/prm_locator_hue at K = 8, 16, 32, 64 on three cells, evaluation seeds, 50 scenes each.
# The K = 32 rows are the headline run's; everything else runs here. OUT must not exist.
set -e
OUT=${1:?usage: sweep.sh OUT}; V=models/checkpoints/prm_locator_hue
CELLS="pick_place/seen pick_place/unseen_position stack_bowls/unseen_position"
mkdir -p $OUT
python - <<'PY' "$OUT"
import json, sys
cells = {("pick_place", "seen"), ("pick_place", "unseen_position"), ("stack_bowls", "unseen_position")}
with open("docs/results/headline/results.jsonl") as f, open(sys.argv[1] + "/results.jsonl", "w") as out:
    for line in f:
        r = json.loads(line)
        if (r["task"], r["condition"]) in cells and r["method"] in ("rover_dg", "rover_random"):
            out.write(line)
PY
rover-drake eval --policy dp --seeds eval --episodes 50 --methods rover_dg rover_random --K 8 16 32 64 \
    --tasks $CELLS --verifier $V --workers 2 --out $OUT
