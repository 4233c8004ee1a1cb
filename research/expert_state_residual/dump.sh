#!/bin/sh
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
V="$W/demos_val/pick_place_seen $W/demos_val/push_button_seen $W/demos_val/stack_bowls_seen"
V0="/root/rover-work/s40/rank/demos_val/pick_place_seen /root/rover-work/s40/rank/demos_val/push_button_seen /root/rover-work/s40/rank/demos_val/stack_bowls_seen"
T="$W/demos_train/pick_place_seen $W/demos_train/push_button_seen $W/demos_train/stack_bowls_seen"
if [ "$1" = a ]; then
  [ -f $W/train_s0.npz ] || python $W/dump.py 0 $W/train_s0.npz $T
  [ -f $W/val0_s0.npz ] || python $W/dump.py 0 $W/val0_s0.npz $V0
else
  [ -f $W/val1_s0.npz ] || python $W/dump.py 0 $W/val1_s0.npz $V
  [ -f $W/val1_s1.npz ] || python $W/dump.py 1 $W/val1_s1.npz $V
  [ -f $W/val0_s1.npz ] || python $W/dump.py 1 $W/val0_s1.npz $V0
fi
