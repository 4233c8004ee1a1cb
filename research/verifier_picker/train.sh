#!/bin/sh
# As run on 2026-12-22 (AMD EPYC, AVX2; one torch thread per process), from the repository root. S: the DAgger
# episodes and proposals of ../prm_rover_dagger/ (onr/ = RoVer with the shipped PRM executing, seeds 3 000-3 059
# per task; onp/ = the DP alone, 3 100-3 129; props/ = the DP's 8 proposals at each of their ticks). Out of git.
set -e
export OMP_NUM_THREADS=1
P=docs/results/verifier_picker/picker.py
pairs=""
for src in onr onp; do for t in pick_place push_button stack_bowls; do
  pairs="$pairs $S/$src/${t}_seen:$S/props/${src}_${t}_seen"
done; done
python $P features runs/feats_dagger.npz $pairs                                  # 19 591 ticks, ~15 min
python $P train runs/feats_dagger.npz --out runs/run_a --epochs 30               # target: 6-D closeness
python $P train runs/feats_dagger.npz --out runs/run_xy --epochs 30 --dims xy    # target: x, y closeness
# DAgger at the picker's own states: run_xy executing, seen scenes of train seeds 3 200-3 299 per task
python docs/results/verifier_picker/rec.py runs/run_xy runs/dag1 pick_place,push_button,stack_bowls 3200 30
python docs/results/verifier_picker/rec.py runs/run_xy runs/dag1 pick_place,push_button,stack_bowls 3230 70
python $P merge runs/dag1.npz runs/dag1                                          # 5 300 ticks, 300 episodes
python $P train runs/feats_dagger.npz "runs/dag1.npz*4" --out runs/run_xy2 --epochs 30 --dims xy
# closed-loop screens on the 60 validation scenes of ../closed_loop_17c_val/
C=pick_place/seen,pick_place/unseen_position,stack_bowls/unseen_position
python docs/results/closed_loop_17c_val/cl.py screen1.jsonl $C pick:runs/run_xy,pick:runs/run_a 50700 20
python docs/results/closed_loop_17c_val/cl.py screen2.jsonl $C pick:runs/run_xy2 50700 20
python docs/results/closed_loop_17c_val/cl.py screen3.jsonl pick_place/seen,push_button/seen,stack_bowls/seen base,pick:runs/run_xy2 50900 20
python docs/results/closed_loop_17c_val/cl.py screen3.jsonl pick_place/seen base,pick:runs/run_xy2 50920 40
python docs/results/closed_loop_17c_val/cl.py screen3.jsonl pick_place/seen base,pick:runs/run_xy2 50960 60
python docs/results/verifier_picker/rec.py runs/run_xy2 runs/unseen_val pick_place 51100 30 unseen_position
python $P merge runs/unseen_val.npz runs/unseen_val     # then picker.shares on all its ticks (README table)
