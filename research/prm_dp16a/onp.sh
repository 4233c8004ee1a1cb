#!/bin/sh
# on-policy episodes of training seeds 500-539 per task: DP run 16a executes, the expert labels; then 16a's proposals
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
while pgrep -f colC.sh >/dev/null; do sleep 10; done
CK=/work/main/models/checkpoints/dp
for t in push_button stack_bowls pick_place; do
  rover-drake collect --task $t --episodes 40 --seed 500 --policy-checkpoint $CK --out onp/${t}_seen
done
for t in push_button stack_bowls pick_place; do
  rover-drake prm-proposals --data onp/${t}_seen --policy-checkpoint $CK --threads 1 --out props_onp/${t}_seen
done
