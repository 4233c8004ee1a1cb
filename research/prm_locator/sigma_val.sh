#!/bin/bash
# The expansion scale against random expansion, prm_locator_hue, validation seeds 50 000-50 014 (105 scenes).
# Writes the folders of docs/results/prm_locator_hue_val/sigma/. One worker each, beside other jobs.
set -e
V=models/checkpoints/prm_locator_hue; OUT=${1:?usage: sigma_val.sh OUT}
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_random --verifier $V --workers 1 --out $OUT/rover_random_sigma0.1
for s in 0.05 0.2; do
  rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --expansion-sigma $s --verifier $V \
      --workers 1 --out $OUT/rover_dg_sigma$s
done
# the cone's half-angle at sigma 0.1 (default 30 degrees)
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --alpha 60 --verifier $V --workers 1 \
    --out $OUT/rover_dg_alpha60
