#!/bin/bash
# Issue 35's new 24-task head, from the fixed-commit worktree <a worktree at 9fb42f4> (9fb42f4).
set -euo pipefail
cd <a worktree at 9fb42f4>
export PYTHONPATH=<a worktree at 9fb42f4> MUJOCO_GL=egl
PY=python
RD="$PY -m rewarding_dino_gym.cli"
C=examples/results/rl-grid/checkpoints
GRID="assembly-v3 button-press-topdown-v3 door-open-v3 drawer-open-v3 faucet-close-v3 plate-slide-v3 window-close-v3 window-open-v3"
POL=""; for t in $GRID; do for f in $C/${t}_*_s[01]*.zip; do POL="$POL $t=$f"; done; done
R="--size 64 --cameras gripperPOV corner --mesh-keep 0.2 --jitter-pos 0.01 --jitter-rot-deg 3 --max-steps 150 --workers 2"
TASKS=$($PY -c "from rewarding_dino_gym.presets import PRESETS; print(' '.join(PRESETS['cpu-rl-24task'].tasks))")
echo "policies: $POL"; date
[ -f runs/head-v3/data/train/.collected ] || { $RD collect --out runs/head-v3/data/train --tasks $TASKS --seed 0 --random-episodes 48 --expert-episodes 48 \
  --policy-episodes 24 --policies $POL $R && touch runs/head-v3/data/train/.collected; }
date
[ -f runs/head-v3/data/train/.embedded ] || { $RD embed runs/head-v3/data/train --kept-only --encoder-kwargs '{"depth": 4}' && touch runs/head-v3/data/train/.embedded; }
date
[ -d runs/head-v3/run/best ] || $RD train runs/head-v3/data/train/features --out runs/head-v3/run --preset cpu-rl-24task
date
[ -f runs/head-v3/data/eval/.collected ] || { $RD collect --out runs/head-v3/data/eval --tasks $TASKS drawer-close-v3 --seed 1 --random-episodes 3 \
  --expert-episodes 3 $R && touch runs/head-v3/data/eval/.collected; }
date
$RD evaluate runs/head-v3/run/best runs/head-v3/data/eval --out runs/head-v3/report
$RD evaluate runs/head-v3/run/best runs/policy-eval-s2-150 --out runs/head-v3/report-policy-s2-150
$RD evaluate runs/head-v3/run/best runs/policy-eval-s2-500 --out runs/head-v3/report-policy-s2-500
date; echo DONE
