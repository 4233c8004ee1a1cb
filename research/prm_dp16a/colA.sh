#!/bin/sh
# PRM data for a PRM seeing through DP run 16a: expert demos of training seeds 400-499 and 16a's proposals on them
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
for t in "$@"; do
  rover-drake collect --task $t --condition seen --episodes 100 --seed 400 --out prm_demos/${t}_seen
done
for t in "$@"; do
  rover-drake prm-proposals --data prm_demos/${t}_seen --policy-checkpoint /work/main/models/checkpoints/dp --threads 1 --out props16a/${t}_seen
done
