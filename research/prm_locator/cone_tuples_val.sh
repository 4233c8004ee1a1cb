#!/bin/bash
# Cone tuples for the PRM through locator_hue: the shipped recipe with a share F of its tuples drawn as one
# recorded DP proposal and a RoVer-DG cone grown from it (cone_tuple_fraction), screened in closed loop on the 105
# validation scenes, expanding at the shipped 0.1. The shipped PRM's held-out cone ranking is read on the same split.
# D: the collection of prm_locator's card (D/<task>_seen_8000); P: the DP's proposals recorded on it
# (policy_tuples_val.sh); OUT: run folders. One thread per process.
set -e
D=${1:?usage: cone_tuples_val.sh D P OUT}; P=${2:?usage: cone_tuples_val.sh D P OUT}; OUT=${3:?usage: cone_tuples_val.sh D P OUT}
python research/prm_locator/held_out_ranking.py --verifier models/checkpoints/prm_locator_hue --data $D/*_seen_8000 \
    --proposals $P/*_seen_8000 --out $OUT/prm_locator_hue_held_out.json
for f in 0.5 1.0; do
  rover-drake train-prm --data $D/*_seen_8000 --perception-checkpoint models/checkpoints/locator_hue \
      --set image_size=128 --subsample 0.2 --proposals $P/*_seen_8000 --set cone_tuple_fraction=$f \
      --threads 1 --out $OUT/cone$f
  rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/cone$f/final \
      --expansion-sigma 0.1 --workers 2 --out $OUT/cone$f/closed_loop
done
