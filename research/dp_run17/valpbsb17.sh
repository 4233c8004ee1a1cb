#!/bin/sh
# push_button and stack_bowls for 17c and 17d on the validation seeds 16a was checked on (50 100-50 119).
set -e
for r in 17c 17d; do
  rover-drake eval --policy dp --policy-checkpoint dp${r}_fp16 --tasks push_button/seen stack_bowls/seen \
      --methods base --seeds val --seed-offset 100 --episodes 20 --workers 2 --out valpbsb_$r > valpbsb_$r.log 2>&1
done
