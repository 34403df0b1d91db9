#!/bin/bash
# The ensemble head's offline report on collect_eval.sh's data (run from the repository root after it): the seed-1
# evaluation set, and the held-out seed-2 PPO checkpoints' states at 150 and 500 steps, as head candidate v4's
# reports were made (../../rl-grid-s345/head-candidate-v4/train.sh); fp32 tokens, as those reports' were. Head v4 is
# evaluated again on the same data first: its report.json must equal the committed one (the same data, byte for
# byte), so the ensemble's numbers compare with its members' committed reports.
set -euo pipefail
export MUJOCO_GL=egl
RD="python -m rewarding_dino_gym.cli"
E=research/results/rl-grid-s678/ensemble-head
V4=research/results/rl-grid-s345/head-candidate-v4/uniform
D=runs/head-ensemble
[ -f $D/data/eval/.collected ] || { echo "missing $D/data/eval/.collected: run collect_eval.sh first"; exit 1; }
date
$RD evaluate $V4/model $D/data/eval --features $D/data/eval/features --precision fp32 --out runs/v4-again/report
python - <<'PY'
import json
a = json.load(open("runs/v4-again/report/report.json")); b = json.load(open("research/results/rl-grid-s345/head-candidate-v4/uniform/report/report.json"))
keys = ("overall", "tasks")
same = all(a[k] == b[k] for k in keys)
print("v4 re-evaluated on this data: overall and per-task numbers", "EQUAL" if same else "DIFFER", "to its committed report")
PY
$RD evaluate $E/model $D/data/eval --features $D/data/eval/features --precision fp32 --out $E/report
for n in 150 500; do  # the policy-state sets, where collected (collect_eval.sh makes them after the evaluation set)
  [ -f runs/policy-eval-s2-$n/.collected ] || { echo "runs/policy-eval-s2-$n not collected: its report skipped"; continue; }
  $RD evaluate $E/model runs/policy-eval-s2-$n --features runs/policy-eval-s2-$n/features --precision fp32 \
    --out $E/report-policy-s2-$n
done
date; echo DONE
