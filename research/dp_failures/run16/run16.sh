#!/bin/sh
# Runs 16a (counterfactual grounding) and 16b (its control), both fine-tuned from the shipped run 15
# (models/checkpoints/dp) on new demonstrations from the training seed range. One torch thread each, side by side.
set -e
rover-drake collect --task pick_place --episodes 100 --seed 2000 --out demos/pp_a
rover-drake collect --task pick_place --episodes 50 --seed 2100 --out demos/pp_b
rover-drake collect --task pick_place --episodes 150 --seed 2150 --out demos/pp_c
rover-drake collect --task pick_place --episodes 60 --seed 2300 --out demos/pp_d
rover-drake collect --task push_button --episodes 50 --seed 2000 --out demos/pb
rover-drake collect --task stack_bowls --episodes 50 --seed 2000 --out demos/sb
DATA="demos/pp_a demos/pp_b demos/pp_c demos/pp_d demos/pb demos/sb"
COMMON="--epochs 2 --lr 5e-5 --set image_film=true --set grounding_weight=1.0 --set start_window_fraction=0.25 \
 --set overhead_crop=[38,22,64] --set n_action_steps=4 --set random_shift=2 --threads 1 --rollout-every 0 \
 --init models/checkpoints/dp"
rover-drake train-policy --data $DATA --out runs/dp16a $COMMON --set grounding_counterfactual=true &
rover-drake train-policy --data $DATA --out runs/dp16b $COMMON &
wait
# closed loop, the DP alone, pick_place/seen validation seeds 50100-50139 (failure classes)
for r in a b; do
  python docs/results/dp_failures/failures.py --seeds 50100 50139 --policy-checkpoint runs/dp16$r/final \
      --out docs/results/dp_failures/run16/pp_seen_val_16$r.jsonl
done
rover-drake eval --policy dp --policy-checkpoint runs/dp16a/final --tasks push_button/seen stack_bowls/seen \
    --methods base --seeds val --seed-offset 100 --episodes 20 --workers 2 --out eval16a_pbsb
