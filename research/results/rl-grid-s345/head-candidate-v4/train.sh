#!/bin/bash
# Issue 35, head candidate v4: both heads and their reports (run from the root of a checkout at the commit named
# in README.md, with collect.sh's runs/ beside it; waits for collect.sh's markers, so both may start together).
set -euo pipefail
export MUJOCO_GL=egl PYTHONPATH=$PWD
PATH=${VENV:-../main/.venv}/bin:$PATH  # the environment `pip install -e ".[dev]"` made
RD="python -m rewarding_dino_gym.cli"
D=runs/head-v4
wait_for() { while [ ! -f "$1" ]; do sleep 30; done; }
wait_for $D/data/train/.embedded
for v in ${VARIANTS:-uniform share20}; do
  extra=""; case $v in share*) extra="--policy-share 0.${v#share}";; esac
  date; [ -f $D/$v/.trained ] || { $RD train $D/data/train/features --out $D/$v --preset cpu-rl-24task $extra \
    && touch $D/$v/.trained; }
done
wait_for $D/data/eval/.collected; wait_for runs/policy-eval-s2-150/.collected; wait_for runs/policy-eval-s2-500/.collected
for v in ${VARIANTS:-uniform share20}; do
  date; $RD evaluate $D/$v/best $D/data/eval --features $D/data/eval/features --out $D/$v/report
  for n in 150 500; do
    $RD evaluate $D/$v/best runs/policy-eval-s2-$n --features runs/policy-eval-s2-$n/features --out $D/$v/report-policy-s2-$n
  done
done
date; echo DONE
