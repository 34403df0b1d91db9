#!/bin/bash
# The ensemble head's offline report: its evaluation data, collected as head candidate v4's were
# (../../rl-grid-s345/head-candidate-v4/collect.sh, the evaluation part): the seed-1 evaluation set of the 24
# training tasks and held-out drawer-close, and the held-out seed-2 PPO checkpoints' states at 150 and 500 steps.
# Run from the repository root. The same code and seeds give the same datasets as v4's (its committed reports were
# made on them; evaluate.sh re-evaluates v4 on them and compares).
set -euo pipefail
export MUJOCO_GL=egl
RD="python -m rewarding_dino_gym.cli"
C=research/results/rl-grid/checkpoints
GRID="assembly-v3 button-press-topdown-v3 door-open-v3 drawer-open-v3 faucet-close-v3 plate-slide-v3 window-close-v3 window-open-v3"
POL2=""; for t in $GRID; do for f in $C/${t}_*_s2*.zip; do POL2="$POL2 $t=$f"; done; done
R="--size 64 --cameras gripperPOV corner --mesh-keep 0.2 --jitter-pos 0.01 --jitter-rot-deg 3 --workers ${WORKERS:-2}"
TASKS=$(python -c "from rewarding_dino_gym.training.presets import PRESETS; print(' '.join(PRESETS['cpu-rl-24task'].tasks))")
D=runs/head-ensemble
date
[ -f $D/data/eval/.collected ] || { $RD collect --out $D/data/eval --tasks $TASKS drawer-close-v3 --seed 1 \
  --random-episodes 3 --expert-episodes 3 --max-steps 150 $R && touch $D/data/eval/.collected; }
for n in 150 500; do
  [ -f runs/policy-eval-s2-$n/.collected ] || { $RD collect --out runs/policy-eval-s2-$n --tasks $GRID --seed 1 \
    --random-episodes 3 --expert-episodes 3 --policy-episodes 6 --max-steps $n $R --policies $POL2 \
    && touch runs/policy-eval-s2-$n/.collected; }
done
date; echo DONE
