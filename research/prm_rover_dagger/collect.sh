#!/bin/bash
# collect.sh JOB...: "task:episodes:seed:kind" jobs in order on one core (kind rover / dp: collect; for props the
# first field is a data folder). As run, on two cores (WORK = the current folder; onr/, onp/, props/ land there):
#   ./collect.sh pick_place:60:3000:rover push_button:60:3000:rover pick_place:30:3100:dp \
#                onr/pick_place_seen:0:0:props onr/push_button_seen:0:0:props onp/pick_place_seen:0:0:props
#   ./collect.sh stack_bowls:60:3000:rover stack_bowls:30:3100:dp push_button:30:3100:dp \
#                onr/stack_bowls_seen:0:0:props onp/stack_bowls_seen:0:0:props onp/push_button_seen:0:0:props
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
D=${ROVER_DRAKE_ROOT:-$PWD}/models/checkpoints  # ROVER_DRAKE_ROOT: the repository
for job in "$@"; do
  IFS=: read t n s kind <<< "$job"
  if [ "$kind" = rover ]; then
    rover-drake collect --task $t --condition seen --episodes $n --seed $s --policy-checkpoint $D/dp --prm-checkpoint $D/prm_small --out onr/${t}_seen --quiet
  elif [ "$kind" = dp ]; then
    rover-drake collect --task $t --condition seen --episodes $n --seed $s --policy-checkpoint $D/dp --out onp/${t}_seen --quiet
  elif [ "$kind" = props ]; then
    rover-drake prm-proposals --data $t --threads 1 --out props/$(basename $(dirname $t))_$(basename $t)
  fi
done
echo chain done
