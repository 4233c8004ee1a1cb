#!/bin/sh
# the PRM alone on the same draws as rank2.sh (the same seeds draw the same candidates)
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
V2="$W/demos_val2/pick_place_seen $W/demos_val2/push_button_seen $W/demos_val2/stack_bowls_seen"
O="$W/onp_val/pick_place_seen $W/onp_val/push_button_seen $W/onp_val/stack_bowls_seen"
run() { [ -f $W/rank/$1/ranking.json ] || rover-drake prm-ranking --proposals dp --dtype fp32 --seed $2 --data $3 --out $W/rank/$1; }
if [ "$1" = a ]; then run alone_expert_50030_seed2 2 "$V2"; else run alone_onpolicy_50200_seed3 3 "$O"; fi
