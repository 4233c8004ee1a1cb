#!/bin/sh
# Expansion sigma on DP run 17c, validation seeds 50 600-50 619 (offset 600 of `val`), the three task-conditions
# where the base is weakest: the oracle (its reach) at sigma 0.1 / 0.2 / 0.3 over 20 scenes per cell, the base
# once, and RoVer-DG with the shipped PRM at sigma 0.1 / 0.2 over the first 10. Two of these at a time, one core each.
set -e
export OMP_NUM_THREADS=1
C="pick_place/seen pick_place/unseen_object stack_bowls/unseen_position"
E="rover-drake eval --policy dp --tasks $C --seeds val --seed-offset 600 --workers 1"
$E --episodes 20 --methods base oracle --expansion-sigma 0.1 --out s0.1
$E --episodes 20 --methods oracle --expansion-sigma 0.2 --out s0.2
$E --episodes 20 --methods oracle --expansion-sigma 0.3 --out s0.3
$E --episodes 10 --methods rover_dg --expansion-sigma 0.1 --out dg0.1
$E --episodes 10 --methods rover_dg --expansion-sigma 0.2 --out dg0.2
$E --episodes 10 --methods rover_dg --expansion-sigma 0.1 --prm-score head --out dghead0.1  # the reward head alone
# exploratory: the estimate term replaced by cos(a, e) / (2 tau^2) (cosine.py patches the PRM in its own process)
python cosine.py dgcos0.1_a pick_place/seen stack_bowls/unseen_position
python cosine.py dgcos0.1_b pick_place/unseen_object
