#!/bin/sh
# after core A's job: more push_button anchor demos (training seeds 0-199) so each task has a few thousand ticks
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
while kill -0 $1 2>/dev/null; do sleep 10; done
rover-drake collect --task push_button --condition seen --episodes 200 --seed 0 --out anchor_demos/push_button_seen
