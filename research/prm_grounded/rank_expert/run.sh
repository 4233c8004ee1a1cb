#!/bin/sh
# Expert-state ranking of the DAgger fine-tunes (2026-12-22, AMD EPYC, one core each, fp32). R: the runs folders
# (out of git: ../runs for P1 and P2, ../../prm_rover_dagger/runs for R1).
set -e
export OMP_NUM_THREADS=1
for t in pick_place push_button stack_bowls; do
  rover-drake collect --task $t --condition seen --episodes 10 --seed 50000 --out demos_val/${t}_seen
done
D="demos_val/pick_place_seen demos_val/push_button_seen demos_val/stack_bowls_seen"
for m in P1 P2 R1; do for s in 0 1; do
  rover-drake prm-ranking --data $D --proposals dp --prm $R/$m/final --seed $s --out ${m}_seed$s
done; done
for s in 0 1; do
  rover-drake prm-ranking --data $D --proposals dp --prm models/checkpoints/prm_small --seed $s --out shipped_seed$s
done
