#!/bin/sh
# closed loop on val seeds 51 900-51 919, the three seen cells, K = 32: with the fitted prior, then the PRM alone
set -e
export OMP_NUM_THREADS=1
. /root/venv/bin/activate
W=/root/rover-work/s42
cd /work/main
C="pick_place/seen push_button/seen stack_bowls/seen"
rover-drake eval --policy dp --tasks $C --methods base consensus rover_random rover_dg --K 32 --seeds val --seed-offset 1900 --episodes 20 --consensus-prior models/checkpoints/prm_small/consensus_prior.json --dtype fp32 --workers 2 --out $W/cl_prior
rover-drake eval --policy dp --tasks $C --methods rover_random rover_dg --K 32 --seeds val --seed-offset 1900 --episodes 20 --dtype fp32 --workers 2 --out $W/cl_plain
