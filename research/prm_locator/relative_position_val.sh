#!/bin/bash
# The PRM through locator_hue without the table's absolute x, y in its prefix (locator_absolute = false): the
# shipped recipe otherwise, two training seeds, each screened in closed loop on the 105 validation scenes. The
# proposals (policy_tuples_val.sh) are only validated on: they give the held-out cone-ranking metric.
# D: the collection of prm_locator's card (D/<task>_seen_8000); P: the DP's proposals recorded on it; OUT: run
# folders. One thread per process.
set -e
D=${1:?usage: relative_position_val.sh D P OUT}; P=${2:?usage: relative_position_val.sh D P OUT}; OUT=${3:?usage: relative_position_val.sh D P OUT}
for seed in 0 1; do
  rover-drake train-prm --data $D/*_seen_8000 --perception-checkpoint models/checkpoints/locator_hue \
      --set image_size=128 --subsample 0.2 --proposals $P/*_seen_8000 --set locator_absolute=false --seed $seed \
      --threads 1 --out $OUT/seed$seed
  rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/seed$seed/final \
      --expansion-sigma 0.1 --workers 2 --out $OUT/seed$seed/closed_loop
done
