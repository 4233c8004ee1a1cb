#!/bin/bash
# The anchor noise scale of the PRM through locator_hue: one scale at 0.25 or 0.5 (sigma_base), or the paper's 0.1
# with half the anchors at 0.5 (sigma_far, far_fraction), those far ones training the direction only or both heads
# (far_losses). Each is screened per tick on the DP's own states
# (expansion_per_tick.py) and in closed loop on the 105 validation scenes, expanding at the shipped 0.1.
# D: the collection of prm_locator's card (D/<task>_seen_8000); V: the on-policy validation episodes of
# seeds 52 300-52 309 (V/<task>_<condition>_52300); OUT: run folders. One thread per process.
set -e
D=${1:?usage: anchor_scale_val.sh D V OUT}; V=${2:?usage: anchor_scale_val.sh D V OUT}; OUT=${3:?usage: anchor_scale_val.sh D V OUT}
declare -A SETS=([sigma_base0.25]="--set sigma_base=0.25" [sigma_base0.5]="--set sigma_base=0.5"
                 [far0.5]="--set sigma_far=0.5 --set far_fraction=0.5"
                 [far0.5_direction]="--set sigma_far=0.5 --set far_fraction=0.5 --set far_losses=direction")
for name in sigma_base0.25 sigma_base0.5 far0.5 far0.5_direction; do
  rover-drake train-prm --data $D/*_seen_8000 --perception-checkpoint models/checkpoints/locator_hue \
      --set image_size=128 --subsample 0.2 ${SETS[$name]} --threads 1 --out $OUT/$name
  python research/prm_locator/expansion_per_tick.py --data $V/* --verifier $OUT/$name/final --stride 4 \
      --modes dg_prm random reach_prm --out $OUT/$name/expansion_per_tick.json
  rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --verifier $OUT/$name/final \
      --expansion-sigma 0.1 --workers 2 --out $OUT/$name/closed_loop
done
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_random --verifier $OUT/sigma_base0.5/final \
    --expansion-sigma 0.1 --workers 2 --out $OUT/sigma_base0.5/closed_loop_rover_random
