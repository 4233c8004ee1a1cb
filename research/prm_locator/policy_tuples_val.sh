#!/bin/bash
# Policy-proposal tuples for the PRM through locator_hue: record the shipped DP's proposals on prm_locator_hue's
# 400 training episodes, train at two tuple fractions, screen each on the 105 validation scenes.
# D: the collection of prm_locator's card (D/<task>_seen_8000); OUT: run folders. One thread per process.
set -e
D=${1:?usage: policy_tuples_val.sh D OUT}; OUT=${2:?usage: policy_tuples_val.sh D OUT}
for t in pick_place stack_bowls push_button; do
  rover-drake prm-proposals --data $D/${t}_seen_8000 --threads 1 --out $OUT/props/${t}_seen_8000
done
for f in 0.5 1.0; do
  rover-drake train-prm --data $D/*_seen_8000 --perception-checkpoint models/checkpoints/locator_hue \
      --set image_size=128 --subsample 0.2 --proposals $OUT/props/*_seen_8000 --set policy_tuple_fraction=$f \
      --threads 1 --out $OUT/prm_f$f
  rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/prm_f$f/final \
      --workers 1 --out $OUT/cl_f$f
done
