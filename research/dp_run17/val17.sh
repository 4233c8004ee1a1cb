#!/bin/sh
# Choosing between 16a (shipped), 17c and 17d: the DP alone on pick_place/seen, validation seeds 50 500-50 549,
# which no earlier choice used. Two worker processes, one torch thread each.
set -e
for r in 17c 17d; do
  python -c "import torch; from rover_drake.policies.diffusion import DiffusionModel as M; \
M.from_pretrained('runs/dp$r/final').save_pretrained('dp${r}_fp16', weights_dtype=torch.float16)"
done
for r in 16a:models/checkpoints/dp 17c:dp17c_fp16 17d:dp17d_fp16; do
  name=${r%%:*}; ckpt=${r#*:}
  rover-drake eval --policy dp --policy-checkpoint $ckpt --tasks pick_place/seen --methods base --seeds val \
      --seed-offset 500 --episodes 50 --workers 2 --out val_$name > val_$name.log 2>&1
done
