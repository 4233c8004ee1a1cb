#!/bin/sh
# fresh val expert demos 50030-50059 (confirming the pre-registered rule); on-policy val 50200-50209 (DP's own states)
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
if [ "$1" = expert ]; then
 for t in pick_place push_button stack_bowls; do
  [ -f $W/demos_val2/${t}_seen/.done ] && continue
  rm -rf $W/demos_val2/${t}_seen
  rover-drake collect --task $t --condition seen --episodes 30 --seed 50030 --out $W/demos_val2/${t}_seen
  touch $W/demos_val2/${t}_seen/.done
 done
 V="$W/demos_val2/pick_place_seen $W/demos_val2/push_button_seen $W/demos_val2/stack_bowls_seen"
 [ -f $W/val2_s0.npz ] || python $W/dump.py 0 $W/val2_s0.npz $V
 [ -f $W/val2_s1.npz ] || python $W/dump.py 1 $W/val2_s1.npz $V
else
 for t in pick_place push_button stack_bowls; do
  [ -f $W/onp_val/${t}_seen/.done ] && continue
  rm -rf $W/onp_val/${t}_seen
  rover-drake collect --task $t --condition seen --episodes 10 --seed 50200 --policy-checkpoint models/checkpoints/dp --out $W/onp_val/${t}_seen
  touch $W/onp_val/${t}_seen/.done
 done
 V="$W/onp_val/pick_place_seen $W/onp_val/push_button_seen $W/onp_val/stack_bowls_seen"
 [ -f $W/onp_s2.npz ] || python $W/dump.py 2 $W/onp_s2.npz $V
fi
