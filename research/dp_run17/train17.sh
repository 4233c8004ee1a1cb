#!/bin/sh
# Runs 17c and 17d, both fine-tuned from the shipped run 16a (models/checkpoints/dp) with 16a's recipe, on
# demonstrations the DP never trained on (training seeds). 17c: the new data only, 2 epochs. 17d: the new data and
# 16a's own 460 demonstrations, 1 epoch (about the same number of steps). One torch thread each, side by side.
# Paths as in docs/results/dp_failures/run16/run16.sh: models/ is the repository's, the data folders this run's.
set -e
P17=../p17/prm_demos
NEW="demos/pp_a demos/pp_b $P17/pick_place_seen $P17/push_button_seen $P17/stack_bowls_seen"
OLD="../r16/demos/pp_a ../r16/demos/pp_b ../r16/demos/pp_c ../r16/demos/pp_d ../r16/demos/pb ../r16/demos/sb"
COMMON="--lr 5e-5 --set image_film=true --set grounding_weight=1.0 --set grounding_counterfactual=true \
 --set start_window_fraction=0.25 --set overhead_crop=[38,22,64] --set n_action_steps=4 --set random_shift=2 \
 --threads 1 --rollout-every 0 --init models/checkpoints/dp"
rover-drake train-policy --data $NEW --out runs/dp17c --epochs 2 $COMMON > train17c.log 2>&1 &
rover-drake train-policy --data $NEW $OLD --out runs/dp17d --epochs 1 $COMMON > train17d.log 2>&1 &
wait
