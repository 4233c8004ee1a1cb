#!/bin/sh
# PRM through DP run 16a's frozen encoders, on 16a's proposals (stage 1 of the prm_small recipe)
# usage: train.sh OUT [extra train-prm args]
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
OUT=$1; shift
D=/root/rover-work/r16/demos
rover-drake train-prm --data $D/pp_a $D/pp_b $D/pp_c $D/pp_d $D/pb $D/sb anchor_demos/push_button_seen \
    prm_demos/pick_place_seen prm_demos/push_button_seen prm_demos/stack_bowls_seen \
    --proposals props16a/pick_place_seen props16a/push_button_seen props16a/stack_bowls_seen \
    --perception-checkpoint /work/main/models/checkpoints/dp \
    --preset small --subsample 1.0 --epochs 10 --threads 1 --set policy_tuple_fraction=1.0 \
    --set lambda_expert=10 --set reward_form=estimate "$@" --out $OUT $( [ -d $OUT/last ] && echo --resume )
