#!/bin/sh
# J2's rankings on both cores once it is trained
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
while [ ! -f runs/J2/final/model.safetensors ] || pgrep -f "train-prm" >/dev/null; do sleep 5; done
V=/root/rover-work/prm16a/demos_val
for s in 0 1; do rover-drake prm-ranking --data $V/pick_place_seen $V/push_button_seen $V/stack_bowls_seen --proposals dp --prm runs/J2/final --seed $s --out rank/J2_expert_seed$s; done &
while pgrep -f "prm-ranking.*runs/J/final" >/dev/null; do sleep 5; done
O=/root/rover-work/prm16a/onp_val16a
rover-drake prm-ranking --data $O/pick_place_seen $O/push_button_seen $O/stack_bowls_seen --proposals dp --prm runs/J2/final --out rank/J2_onpolicy
wait
