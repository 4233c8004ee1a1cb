#!/bin/sh
# The shipped PRM on DP run 17c's proposals: at validation expert states (the demonstrations of
# docs/results/prm_run16a/run.sh, seeds 50 000-50 009 per task), two draws side by side; then at 17c's own states.
set -e
export OMP_NUM_THREADS=1
D="demos_val/pick_place_seen demos_val/push_button_seen demos_val/stack_bowls_seen"
for s in 0 1; do
  rover-drake prm-ranking --data $D --proposals dp --prm models/checkpoints/prm_small --seed $s --out H_expert_seed$s &
done
wait
C="rover-drake collect --episodes 10 --seed 50200 --policy-checkpoint models/checkpoints/dp"
$C --task pick_place --out onp_val17c/pick_place_seen &
$C --task push_button --out onp_val17c/push_button_seen &
wait
$C --task stack_bowls --out onp_val17c/stack_bowls_seen
rover-drake prm-ranking --data onp_val17c/pick_place_seen onp_val17c/push_button_seen onp_val17c/stack_bowls_seen \
    --proposals dp --prm models/checkpoints/prm_small --out H_onpolicy
# a second draw at 17c's own states (2026-12-18)
rover-drake prm-ranking --data onp_val17c/pick_place_seen onp_val17c/push_button_seen onp_val17c/stack_bowls_seen \
    --proposals dp --prm models/checkpoints/prm_small --seed 1 --out H_onpolicy_seed1
