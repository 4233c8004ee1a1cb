#!/bin/bash
# Directions from an expert-pose estimate (PrmConfig.direction_form = "estimate"): the unit way from a candidate to
# the expert head's estimate, in place of the direction head. Two PRMs through locator_hue with the expert head
# (lambda_expert 10; the second also reads the DP's proposals, proposal_context), each copied with direction_form
# set to "estimate" (weights unchanged), screened per tick on the DP's own states and in closed loop on the 105
# validation scenes, against the long-reach rows (long_reach_val.sh). Also the learned directions kept in x, y only.
# D: the collection of prm_locator's card (D/<task>_seen_8000); P: the DP's proposals on it (`rover-drake
# prm-proposals`, P/<task>_seen_8000); V: the on-policy validation episodes of seeds 52 300-52 309; OUT: run folders.
set -e
D=${1:?usage: expert_estimate_val.sh D P V OUT}; P=${2:?usage: expert_estimate_val.sh D P V OUT}
V=${3:?usage: expert_estimate_val.sh D P V OUT}; OUT=${4:?usage: expert_estimate_val.sh D P V OUT}
H=models/checkpoints/prm_locator_hue
TRAIN="--data $D/*_seen_8000 --perception-checkpoint models/checkpoints/locator_hue --set image_size=128 \
       --subsample 0.2 --set lambda_expert=10 --threads 1"
rover-drake train-prm $TRAIN --out $OUT/expert_head &
rover-drake train-prm $TRAIN --proposals $P/*_seen_8000 --set proposal_context=true --out $OUT/expert_head_context
wait
# does the estimate improve with every tick of the same episodes (five times the ticks, the same number of steps)?
rover-drake train-prm ${TRAIN/--subsample 0.2/--subsample 1.0} --epochs 4 --out $OUT/expert_head_all_ticks
for run in expert_head expert_head_context; do
  mkdir -p $OUT/${run}_estimate
  cp $OUT/$run/final/model.safetensors $OUT/${run}_estimate/
  python -c "import json, sys; c = json.load(open(sys.argv[1])); c['direction_form'] = 'estimate'; \
json.dump(c, open(sys.argv[2], 'w'), indent=1)" $OUT/$run/final/config.json $OUT/${run}_estimate/config.json
  python research/prm_locator/expansion_per_tick.py --data $V/* --verifier $OUT/${run}_estimate --stride 4 \
      --sigma 0.3 --modes reach_prm dg_prm random --out $OUT/per_tick/${run}_estimate.json
done
EVAL="--policy dp --seeds val --episodes 15 --methods rover_dg --expansion-sigma 0.3 --workers 1"
E=$OUT/expert_head_estimate
# the learned directions in x, y only (where they are right), under the oracle's reward and the PRM's own
python research/prm_locator/hybrid_closed_loop.py --directions $H --direction-dims 0 1 -- $EVAL --verifier oracle \
    --out $OUT/oracle_reward_xy_directions &
python research/prm_locator/hybrid_closed_loop.py --directions $H --reward $H --direction-dims 0 1 -- $EVAL \
    --verifier oracle --out $OUT/xy_directions
wait
# the estimate's directions under the oracle's reward and under prm_locator_hue's
python research/prm_locator/hybrid_closed_loop.py --directions $E -- $EVAL --verifier oracle \
    --out $OUT/oracle_reward_estimate_directions &
python research/prm_locator/hybrid_closed_loop.py --directions $E --reward $H -- $EVAL --verifier oracle \
    --out $OUT/hue_reward_estimate_directions
wait
# the expert-head recipe on its own, with the paper's direction head, at the shipped sigma: what the auxiliary costs
rover-drake eval --policy dp --seeds val --episodes 15 --methods rover_dg --expansion-sigma 0.1 --workers 1 \
    --verifier $OUT/expert_head/final --out $OUT/expert_head_closed_loop
# the same estimate from the true scene, not pixels: a small MLP on the collection, 40 episodes held out
python research/prm_locator/expert_predictability.py --data $D/*_seen_8000 --out $OUT/predictability.json
