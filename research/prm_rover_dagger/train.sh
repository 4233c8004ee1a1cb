#!/bin/bash
# train.sh OUT LR EPOCHS: fine-tune the shipped PRM on RoVer's and the DP's own on-policy episodes (17c's proposals)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
T="pick_place push_button stack_bowls"
DATA=""; PROPS=""
for t in $T; do DATA="$DATA onr/${t}_seen onp/${t}_seen"; PROPS="$PROPS props/onr_${t}_seen props/onp_${t}_seen"; done
rover-drake train-prm --data $DATA --proposals $PROPS --init-from ${ROVER_DRAKE_ROOT:-$PWD}/models/checkpoints/prm_small \
  --subsample 1.0 --epochs $3 --lr $2 --threads 1 --out runs/$1 $( [ -d runs/$1/last ] && echo --resume )
