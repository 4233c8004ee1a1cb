#!/bin/sh
# as train.sh, expert states only: 17c's proposals (p29) and 16a's (p17/prm_demos); no on-policy episodes
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p30
OUT=$1; shift
A=/root/rover-work/p29; B=/root/rover-work/p17
rover-drake train-prm --data $A/demos/pick_place_seen $A/demos/push_button_seen $A/demos/stack_bowls_seen \
    $B/prm_demos/pick_place_seen $B/prm_demos/push_button_seen $B/prm_demos/stack_bowls_seen \
    --proposals $A/props17c/pick_place_seen $A/props17c/push_button_seen $A/props17c/stack_bowls_seen \
    $B/props16a/pick_place_seen $B/props16a/push_button_seen $B/props16a/stack_bowls_seen \
    --perception-checkpoint /work/main/models/checkpoints/dp \
    --preset small --subsample 1.0 --epochs 8 --threads 1 --set policy_tuple_fraction=1.0 \
    --set lambda_expert=10 --set reward_form=estimate "$@" --out $OUT $( [ -d $OUT/last ] && echo --resume )
