#!/bin/sh
# prm-ranking under the fitted prior: fresh val 50030-50059 (two draws), 50000-50029 (two draws), DP's own states
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
P=/work/main/models/checkpoints/prm_small/consensus_prior.json
cd /work/main
V2="$W/demos_val2/pick_place_seen $W/demos_val2/push_button_seen $W/demos_val2/stack_bowls_seen"
V="/root/rover-work/s40/rank/demos_val/pick_place_seen /root/rover-work/s40/rank/demos_val/push_button_seen /root/rover-work/s40/rank/demos_val/stack_bowls_seen $W/demos_val/pick_place_seen $W/demos_val/push_button_seen $W/demos_val/stack_bowls_seen"
O="$W/onp_val/pick_place_seen $W/onp_val/push_button_seen $W/onp_val/stack_bowls_seen"
run() { [ -f $W/rank/$1/ranking.json ] || rover-drake prm-ranking --proposals dp --consensus-prior $P --dtype fp32 --seed $2 --data $3 --out $W/rank/$1; }
if [ "$1" = a ]; then
  run expert_50030_seed0 0 "$V2"; run expert_50000_seed0 0 "$V"; run onpolicy_50200_seed2 2 "$O"
else
  run expert_50030_seed1 1 "$V2"; run expert_50000_seed1 1 "$V"
fi
