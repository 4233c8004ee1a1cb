#!/bin/sh
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
T="$W/demos_train/pick_place_seen $W/demos_train/push_button_seen $W/demos_train/stack_bowls_seen"
rover-drake fit-consensus-prior --data $T --stride 1 --seed 0 --out $W/prior/consensus_prior.json
