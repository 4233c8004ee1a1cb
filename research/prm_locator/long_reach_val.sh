#!/bin/bash
# A longer cone step (expansion sigma 0.3 where the shipped one is 0.1): the ceiling (the oracle's reward and
# directions), the far-anchor run's directions under the oracle's reward, and that run alone; the 105 validation
# scenes, K = 32. Then the per-tick picture at sigma 0.2 and 0.3 on the on-policy episodes V (seeds 52 300-52 309).
# FAR: the anchor-scale run with sigma_base 0.5 (anchor_scale_val.sh). One worker each, side by side.
set -e
FAR=${1:?usage: long_reach_val.sh FAR V OUT}; V=${2:?usage: long_reach_val.sh FAR V OUT}; OUT=${3:?usage: long_reach_val.sh FAR V OUT}
EVAL="--policy dp --seeds val --episodes 15 --methods rover_dg --expansion-sigma 0.3 --workers 1"
rover-drake eval $EVAL --verifier oracle --out $OUT/oracle_cone &
python research/prm_locator/hybrid_closed_loop.py --directions $FAR -- $EVAL --verifier oracle \
    --out $OUT/oracle_reward_sigma_base0.5_directions &
rover-drake eval $EVAL --verifier $FAR --out $OUT/sigma_base0.5
wait
for s in 0.2 0.3; do
  python research/prm_locator/expansion_per_tick.py --data $V/* --verifier models/checkpoints/prm_locator_hue \
      --stride 4 --sigma $s --out $OUT/per_tick/prm_locator_hue_sigma$s.json
  python research/prm_locator/expansion_per_tick.py --data $V/* --verifier $FAR --stride 4 --sigma $s \
      --out $OUT/per_tick/sigma_base0.5_sigma$s.json
done
# how accurate a direction must be at this reach: the oracle's turned by a fixed angle
for e in 10 20; do
  python research/prm_locator/direction_error_closed_loop.py --error-deg $e -- $EVAL --verifier oracle \
      --out $OUT/oracle_turned$e
done
