#!/bin/sh
# rank.sh PRM_FOLDER NAME [which: expert|onp|all]: share of the oracle's gain on DP run 16a's proposals
set -e
. /root/venv/bin/activate
export OMP_NUM_THREADS=1
cd /root/rover-work/p17
P=$1; N=$2; W=${3:-all}
V=/root/rover-work/prm16a/demos_val
O=/root/rover-work/prm16a/onp_val16a
if [ $W != onp ]; then
for s in 0 1; do
  [ -f rank/${N}_expert_seed$s/ranking.json ] || rover-drake prm-ranking --data $V/pick_place_seen $V/push_button_seen $V/stack_bowls_seen \
      --proposals dp --prm $P --seed $s --out rank/${N}_expert_seed$s
done
fi
if [ $W != expert ]; then
  [ -f rank/${N}_onpolicy/ranking.json ] || rover-drake prm-ranking --data $O/pick_place_seen $O/push_button_seen $O/stack_bowls_seen \
      --proposals dp --prm $P --out rank/${N}_onpolicy
fi
