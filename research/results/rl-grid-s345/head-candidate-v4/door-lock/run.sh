#!/bin/bash
# Issue 35, door-lock-v3 (the one task where head candidate v4 loses to its best trivial baseline): is it the goal
# or the tokens? Run from the root of a checkout (~8 min on 2 cores). The door data are collected again with
# v4's own commands (collect.sh: seed 0 for training, 48 random + 48 expert layouts; seed 1 for evaluation, 3 + 3),
# for the two door-lock tasks only.
set -euo pipefail
export MUJOCO_GL=egl
R="--size 64 --cameras gripperPOV corner --mesh-keep 0.2 --jitter-pos 0.01 --jitter-rot-deg 3 --workers 2 --max-steps 150"
D=runs/door; OUT=research/results/rl-grid-s345/head-candidate-v4/door-lock
rdino collect --out $D/eval --tasks door-lock-v3 door-unlock-v3 --seed 1 --random-episodes 3 --expert-episodes 3 $R
rdino collect --out $D/train --tasks door-lock-v3 door-unlock-v3 --seed 0 --random-episodes 48 --expert-episodes 48 $R
rdino embed $D/train --kept-only --encoder-kwargs '{"depth": 4}'
# 1. v4 scores door-lock's pairs under its own prompts and under door-unlock's
python -m research.prompt_swap research/results/rl-grid-s345/head-candidate-v4/uniform/model --eval $D/eval \
  --train $D/train --train-features $D/train/features --task door-lock-v3 --other door-unlock-v3 \
  --out $OUT/prompt_swap
# 2. a head of v4's recipe trained on the two door tasks alone (no other task to share the head with)
rdino train $D/train/features --out $D/head2 --preset cpu-rl-24task --tasks door-lock-v3 door-unlock-v3 --epochs 6
rdino evaluate $D/head2/best $D/eval --out $D/report2
cp $D/report2/report.json $D/report2/report.md $D/head2/metrics.csv $D/head2/train_config.json $OUT/door-only-head/
