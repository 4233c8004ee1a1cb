#!/bin/sh
# prm-ranking of runs/NAME/final on 17c's proposals at 20 more validation expert episodes per task (seeds 50 010-50 029)
# usage: rank2.sh NAME SEED
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p30
D="demos_val2/pick_place_seen demos_val2/push_button_seen demos_val2/stack_bowls_seen"
P=runs/$1/final; [ "$1" = shipped ] && P=/work/main/models/checkpoints/prm_small
[ -f rank/$1_expert2_seed$2/ranking.json ] || rover-drake prm-ranking --data $D --proposals dp --prm $P --seed $2 --out rank/$1_expert2_seed$2
