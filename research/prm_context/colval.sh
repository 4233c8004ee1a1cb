#!/bin/sh
# 20 more validation expert demonstrations per task, seeds 50 010-50 029 (next to prm17c/demos_val's 50 000-50 009)
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p30
for t in pick_place push_button stack_bowls; do
  rover-drake collect --task $t --condition seen --episodes 20 --seed 50010 --quiet --out demos_val2/${t}_seen
done
