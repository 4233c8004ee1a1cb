#!/bin/sh
# Ta (executed chunk length) for the shipped 16a on pick_place/seen validation seeds 50100-50139
cd "$(dirname "$0")"
export OMP_NUM_THREADS=1
E="rover-drake eval --tasks pick_place/seen --methods base --seeds val --seed-offset 100 --episodes 40 --workers 1"
$E --action-steps 2 --out ta2 > ta2.log 2>&1 &
$E --action-steps 8 --out ta8 > ta8.log 2>&1 &
wait
$E --action-steps 4 --out ta4 > ta4.log 2>&1 &
$E --action-steps 1 --out ta1 > ta1.log 2>&1 &
wait
