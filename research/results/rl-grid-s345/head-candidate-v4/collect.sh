#!/bin/bash
# Issue 35, head candidate v4: the data (run from the root of a checkout at the commit named in README.md).
# v3's recipe (48 random + 48 expert layouts per task, 150 steps, 64 px, mesh_keep 0.2) with 48 instead of 24
# episodes per grid task of the grid's seed-0/1 PPO checkpoints; seed 2's stay held out (policy-eval-s2-*).
set -euo pipefail
export MUJOCO_GL=egl PYTHONPATH=$PWD
PATH=${VENV:-../main/.venv}/bin:$PATH  # the environment `pip install -e ".[dev]"` made
RD="python -m rewarding_dino_gym.cli"
C=research/results/rl-grid/checkpoints
GRID="assembly-v3 button-press-topdown-v3 door-open-v3 drawer-open-v3 faucet-close-v3 plate-slide-v3 window-close-v3 window-open-v3"
POL=""; for t in $GRID; do for f in $C/${t}_*_s[01]*.zip; do POL="$POL $t=$f"; done; done
POL2=""; for t in $GRID; do for f in $C/${t}_*_s2*.zip; do POL2="$POL2 $t=$f"; done; done
R="--size 64 --cameras gripperPOV corner --mesh-keep 0.2 --jitter-pos 0.01 --jitter-rot-deg 3 --workers 2"
TASKS=$(python -c "from rewarding_dino_gym.training.presets import PRESETS; print(' '.join(PRESETS['cpu-rl-24task'].tasks))")
D=runs/head-v4
echo "train policies: $POL"; date
[ -f $D/data/train/.collected ] || { $RD collect --out $D/data/train --tasks $TASKS --seed 0 --random-episodes 48 \
  --expert-episodes 48 --policy-episodes 48 --policies $POL --max-steps 150 $R && touch $D/data/train/.collected; }
date
[ -f $D/data/train/.embedded ] || { $RD embed $D/data/train --kept-only --encoder-kwargs '{"depth": 4}' && touch $D/data/train/.embedded; }
date
[ -f $D/data/eval/.collected ] || { $RD collect --out $D/data/eval --tasks $TASKS drawer-close-v3 --seed 1 \
  --random-episodes 3 --expert-episodes 3 --max-steps 150 $R && touch $D/data/eval/.collected; }
for n in 150 500; do
  [ -f runs/policy-eval-s2-$n/.collected ] || { $RD collect --out runs/policy-eval-s2-$n --tasks $GRID --seed 1 \
    --random-episodes 3 --expert-episodes 3 --policy-episodes 6 --max-steps $n $R --policies $POL2 \
    && touch runs/policy-eval-s2-$n/.collected; }
done
date; echo DONE
