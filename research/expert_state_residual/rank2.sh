#!/bin/sh
# one more draw at each kind of state (after the first results): fresh expert states seed 2, the DP's own states seed 3
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
P=/work/main/models/checkpoints/prm_small/consensus_prior.json
cd /work/main
V2="$W/demos_val2/pick_place_seen $W/demos_val2/push_button_seen $W/demos_val2/stack_bowls_seen"
O="$W/onp_val/pick_place_seen $W/onp_val/push_button_seen $W/onp_val/stack_bowls_seen"
run() { [ -f $W/rank/$1/ranking.json ] || rover-drake prm-ranking --proposals dp --consensus-prior $P --dtype fp32 --seed $2 --data $3 --out $W/rank/$1; }
if [ "$1" = a ]; then run expert_50030_seed2 2 "$V2"; else run onpolicy_50200_seed3 3 "$O"; fi
