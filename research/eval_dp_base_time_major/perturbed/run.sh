#!/bin/sh
# The 15 scenes whose outcome differs between the two U-Net forms (flips.txt, from paired.py), re-run with
# N(0, (5e-5)^2) added to every returned action (sitecustomize.py: PERTURB, salted by PERTURB_SEED; FORCE_TM=1
# runs the time-major form, else PyTorch's layers), one episode each (they ran two at a time). Run on 2026-12-18 at
# commit 6669a5a (time-major then opt-in; FORCE_TM forced it). Output lines: form noise salt cell offset seed
# success ticks.
set -e
HERE=$(cd "$(dirname "$0")" && pwd)
one() {  # form noise salt cell offset
  out=$(mktemp -d)
  env OMP_NUM_THREADS=1 PYTHONPATH="$HERE" PERTURB=${2#0} PERTURB_SEED=$3 $( [ "$1" = tm ] && echo FORCE_TM=1 ) \
    rover-drake eval --policy dp --methods base --tasks $4 --seeds eval --seed-offset $5 --episodes 1 --out $out \
    > $out.log 2>&1
  python3 -c "import json; r = json.loads(open('$out/results.jsonl').readline()); print('$1 $2 $3 $4 $5', r['seed'], r['success'], r['steps'])"
}
while read cell off kind; do
  for form in tm pt; do one $form 5e-5 1 $cell $off; done
done < "$HERE/flips.txt"
# stack_bowls/seen's four: a second noise draw with PyTorch's layers, and both forms without noise (current code)
for off in 10 17 37 40; do
  one pt 5e-5 2 stack_bowls/seen $off; one tm 0 0 stack_bowls/seen $off; one pt 0 0 stack_bowls/seen $off
done
