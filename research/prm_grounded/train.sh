#!/bin/bash
# train.sh OUT LR EPOCHS (run in the folder holding ../prm_rover_dagger's onr/, onp/ and props/): fine-tune the
# shipped PRM on the same episodes as that folder's R1, seeing through the shipped DP's (run 17c's) encoders
# instead of run 10's
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
ROOT=${ROVER_DRAKE_ROOT:-$PWD}
T="pick_place push_button stack_bowls"
DATA=""; PROPS=""
for t in $T; do DATA="$DATA onr/${t}_seen onp/${t}_seen"; PROPS="$PROPS props/onr_${t}_seen props/onp_${t}_seen"; done
rover-drake train-prm --data $DATA --proposals $PROPS --init-from $ROOT/models/checkpoints/prm_small \
  --perception-checkpoint $ROOT/models/checkpoints/dp \
  --subsample 1.0 --epochs $3 --lr $2 --threads 1 --out runs/$1 $( [ -d runs/$1/last ] && echo --resume )
