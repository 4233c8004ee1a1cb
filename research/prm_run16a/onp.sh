#!/bin/sh
# the shipped PRM on run 16a's proposals at run 16a's own states (as docs/results/prm_run15/H_onpolicy)
set -e
export OMP_NUM_THREADS=1
C="rover-drake collect --episodes 10 --seed 50200 --policy-checkpoint models/checkpoints/dp"
$C --task pick_place --out onp_val16a/pick_place_seen &
$C --task push_button --out onp_val16a/push_button_seen &
wait
$C --task stack_bowls --out onp_val16a/stack_bowls_seen
rover-drake prm-ranking --data onp_val16a/pick_place_seen onp_val16a/push_button_seen onp_val16a/stack_bowls_seen \
    --proposals dp --prm models/checkpoints/prm_small --out H_onpolicy
