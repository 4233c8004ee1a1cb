#!/bin/sh
# The locator verifier and the shipped PRM on DP 17c's proposals at 17c's own states (on-policy val episodes
# 51 200-51 2xx of docs/results/verifier_locator, every sixth tick), the same draws.
set -e
export OMP_NUM_THREADS=1
W=/root/rover-work/s40/rank
V=/root/rover-work/s38/val
cd /work/main
D="$V/pick_place_seen $V/pick_place_unseen_position $V/stack_bowls_seen $V/stack_bowls_unseen_position"
rover-drake prm-ranking --data $D --proposals dp --prm models/checkpoints/locator --stride 6 --out $W/L_onpolicy
rover-drake prm-ranking --data $D --proposals dp --prm models/checkpoints/prm_small --stride 6 --out $W/P_onpolicy
