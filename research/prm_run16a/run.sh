#!/bin/sh
# shipped PRM on DP run 16a's proposals at validation expert states (as docs/results/prm_run15/)
set -e
export OMP_NUM_THREADS=1
for t in pick_place push_button stack_bowls; do
  rover-drake collect --task $t --condition seen --episodes 10 --seed 50000 --out demos_val/${t}_seen
done
rover-drake prm-ranking --data demos_val/pick_place_seen demos_val/push_button_seen demos_val/stack_bowls_seen --proposals dp \
    --prm models/checkpoints/prm_small --seed 0 --out H_expert_seed0
rover-drake prm-ranking --data demos_val/pick_place_seen demos_val/push_button_seen demos_val/stack_bowls_seen --proposals dp \
    --prm models/checkpoints/prm_small --seed 1 --out H_expert_seed1
