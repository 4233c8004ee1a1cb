#!/bin/sh
# pick_place on-policy proposals in two processes: episodes 22-39 on the second core once J is trained
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
while [ ! -f runs/J/final/model.safetensors ]; do sleep 10; done
rover-drake prm-proposals --data onp_view/pick_place_seen --policy-checkpoint /work/main/models/checkpoints/dp --threads 1 --out props_onp_b/pick_place_seen &
while [ ! -f props_onp/pick_place_seen/episode_000021.npz ]; do sleep 5; done
pkill -f "prm-proposals --data onp/pick_place_seen"
wait
cp props_onp_b/pick_place_seen/episode_*.npz props_onp/pick_place_seen/
/root/rover-work/p17/rank.sh /root/rover-work/p17/runs/J/final J
