#!/bin/sh
# stage 2: J fine-tuned on 16a's on-policy episodes (training seeds 500-539) beside the stage-1 data
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
while [ "$(ls props_onp/pick_place_seen/*.npz 2>/dev/null | wc -l)" -lt 40 ] || [ ! -f runs/J/final/model.safetensors ]; do sleep 10; done
D=/root/rover-work/r16/demos
OUT=runs/J2
rover-drake train-prm --data $D/pp_a $D/pp_b $D/pp_c $D/pp_d $D/pb $D/sb anchor_demos/push_button_seen \
    prm_demos/pick_place_seen prm_demos/push_button_seen prm_demos/stack_bowls_seen \
    onp/pick_place_seen onp/push_button_seen onp/stack_bowls_seen \
    --proposals props16a/pick_place_seen props16a/push_button_seen props16a/stack_bowls_seen \
        props_onp/pick_place_seen props_onp/push_button_seen props_onp/stack_bowls_seen \
    --init-from runs/J/final --subsample 1.0 --epochs 1 --lr 1e-4 --threads 1 --out $OUT $( [ -d $OUT/last ] && echo --resume )
