#!/bin/sh
# expert seen demos: train 7000-7029 (fitting the fusion), val 50010-50029 (measuring)
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
START=$1; N=$2; TAG=$3
for t in pick_place push_button stack_bowls; do
  [ -f $W/demos_$TAG/${t}_seen/.done ] && continue
  rm -rf $W/demos_$TAG/${t}_seen
  rover-drake collect --task $t --condition seen --episodes $N --seed $START --out $W/demos_$TAG/${t}_seen
  touch $W/demos_$TAG/${t}_seen/.done
done
