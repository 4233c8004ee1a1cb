#!/bin/sh
# The locator verifier on DP 17c's proposals at validation expert states (docs/results/prm_run17c's episodes).
set -e
export OMP_NUM_THREADS=1
W=/root/rover-work/s40/rank
cd /work/main
for t in pick_place push_button stack_bowls; do
  rover-drake collect --task $t --condition seen --episodes 10 --seed 50000 --out $W/demos_val/${t}_seen
done
D="$W/demos_val/pick_place_seen $W/demos_val/push_button_seen $W/demos_val/stack_bowls_seen"
for s in 0 1; do
  rover-drake prm-ranking --data $D --proposals dp --prm models/checkpoints/locator --seed $s --out $W/L_expert_seed$s
done
