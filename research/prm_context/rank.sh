#!/bin/sh
# prm-ranking of a PRM run's final model on 17c's proposals, exactly as ../prm17c/run.sh measured the shipped one:
# validation expert states (seeds 50 000-50 009 per task) in two draws, then 17c's own states (seeds 50 200-50 209).
# usage: rank.sh NAME (runs/NAME/final); runs its three measurements one after another on one core
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p30
V=/root/rover-work/prm17c
M=runs/$1/final
D="$V/demos_val/pick_place_seen $V/demos_val/push_button_seen $V/demos_val/stack_bowls_seen"
for s in 0 1; do
  [ -f rank/$1_expert_seed$s/ranking.json ] || rover-drake prm-ranking --data $D --proposals dp --prm $M --seed $s --out rank/$1_expert_seed$s
done
[ -f rank/$1_onpolicy/ranking.json ] || rover-drake prm-ranking --data $V/onp_val17c/pick_place_seen $V/onp_val17c/push_button_seen \
    $V/onp_val17c/stack_bowls_seen --proposals dp --prm $M --out rank/$1_onpolicy
