#!/bin/bash
# The shipped PRM's pipeline once more from scratch, on fresh training seeds (9 000-9 199 pick_place, 9 000-9 099
# stack_bowls and push_button): collect on-policy with object poses, train-verifier (train-locator, then train-prm
# through it), then the 105 validation scenes that prm_locator_hue was chosen on. OUT: data and run folders.
set -e
OUT=${1:?usage: second_collection.sh OUT}; DP=models/checkpoints/dp
export OMP_NUM_THREADS=1
rover-drake collect --task pick_place --episodes 200 --seed 9000 --policy-checkpoint $DP --out $OUT/train/pick_place_seen_9000 &
( rover-drake collect --task stack_bowls --episodes 100 --seed 9000 --policy-checkpoint $DP --out $OUT/train/stack_bowls_seen_9000
  rover-drake collect --task push_button --episodes 100 --seed 9000 --policy-checkpoint $DP --out $OUT/train/push_button_seen_9000 )
wait
rover-drake train-verifier --data $OUT/train/* --colour-grounding replace --hue-rotation 0.5 --out $OUT/tv
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/tv/prm/final --workers 2 \
    --out $OUT/closed_loop
# a second PRM training run (seed 1) through the same locator, for the spread on this collection
rover-drake train-prm --data $OUT/train/* --perception-checkpoint $OUT/tv/locator/final --set image_size=128 \
    --subsample 0.2 --threads 1 --seed 1 --out $OUT/prm_seed1
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/prm_seed1/final --workers 2 \
    --out $OUT/closed_loop_seed1
