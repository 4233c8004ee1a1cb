#!/bin/sh
# The proposal-context PRMs, through DP run 17c's frozen encoders, on training ticks with recorded DP proposals:
# 17c's at expert states (p29, seeds 2700-2799) and 16a's (p17/prm_demos, 400-499); with `all`, also 16a's
# on-policy episodes (p17/onp, 500-539). Ran in /root/rover-work/p30; resumable.
#   CZ: train.sh runs/CZ all --set proposal_context=true --epochs 6
#   CE: train.sh runs/CE expert --set proposal_context=true        (at commit 407d592: the correction's default init)
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p30
OUT=$1; SETS=$2; shift 2
A=/root/rover-work/p29; B=/root/rover-work/p17
PAIRS="$A/demos:$A/props17c $B/prm_demos:$B/props16a"
[ "$SETS" = all ] && PAIRS="$PAIRS $B/onp:$B/props_onp"
DATA=""; PROPS=""
for pair in $PAIRS; do  # this order numbers the episodes, so it fixes the validation split
  for t in pick_place push_button stack_bowls; do
    DATA="$DATA ${pair%%:*}/${t}_seen"; PROPS="$PROPS ${pair#*:}/${t}_seen"
  done
done
rover-drake train-prm --data $DATA --proposals $PROPS --perception-checkpoint /work/main/models/checkpoints/dp \
    --preset small --subsample 1.0 --epochs 8 --threads 1 --set policy_tuple_fraction=1.0 \
    --set lambda_expert=10 --set reward_form=estimate "$@" --out $OUT $( [ -d $OUT/last ] && echo --resume )
