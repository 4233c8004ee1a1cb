#!/bin/sh
# New pick_place/seen expert demonstrations for runs 17c and 17d (training seeds 2 400-2 659), two processes side
# by side. The other new data are the PRM's expert demonstrations of seeds 400-499 per task
# (docs/results/prm_dp16a/colA.sh), which no DP run had trained on.
rover-drake collect --task pick_place --episodes 130 --seed 2400 --out demos/pp_a &
rover-drake collect --task pick_place --episodes 130 --seed 2530 --out demos/pp_b &
wait
