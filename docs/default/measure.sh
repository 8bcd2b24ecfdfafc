#!/usr/bin/env bash
# Issue 25, round 10: the cells `ranet-dense` (the default planner since this round) had not yet been measured on.
# The primitive protocol and `single` go on from round 9's runs (copied from docs/dense/runs, then resumed to
# 5 x 100 and 1000 rounds). The `clutter` cells run both planners on the same seeds. Resumable (evaluate --resume); summaries land in docs/default/runs*/<cell>/.
# Usage: bash docs/default/measure.sh [workers]
set -euo pipefail
cd "$(dirname "$0")/../.."
W=${1:-2}
PY=${PY:-.venv/bin/python}
RULE="--checkpoint ranet/weights/ranet_rgbd.safetensors --collision-check observed --workers $W --resume"
ev() {  # folder, then evaluate's flags
  local out=$1; shift
  mkdir -p "$out"
  $PY -m pipelines.evaluate "$@" $RULE --out "$out"
}
from_round9() {  # cell: round 9's episodes as the start
  local cell=$1
  if [ ! -f "docs/default/runs/$cell/episodes.jsonl" ]; then
    mkdir -p "docs/default/runs/$cell"
    cp "docs/dense/runs/$cell/episodes.jsonl" "docs/default/runs/$cell/"
  fi
}
R9="--planner ranet-dense"
from_round9 pile_primitive
ev docs/default/runs/pile_primitive --scene pile --seed 1000000 --rounds 100 --seed-blocks 5 $R9
from_round9 packed_primitive
ev docs/default/runs/packed_primitive --scene packed --seed 1000000 --rounds 100 --seed-blocks 5 $R9
from_round9 single
ev docs/default/runs/single --scene single --seed 100000 --rounds 1000 $R9
ev docs/default/runs/clutter --scene clutter --seed 200000 --rounds 200 --planner ranet-dense
ev docs/default/runs_ranet/clutter --scene clutter --seed 200000 --rounds 200 --planner ranet
ev docs/default/runs/demo_scene --scene clutter --seed 0 --rounds 100 --planner ranet-dense
ev docs/default/runs_ranet/demo_scene --scene clutter --seed 0 --rounds 100 --planner ranet
# gaussian depth noise: 2 blocks (200 rounds), as the honest cells (docs/honest/measure.sh), for time
ev docs/default/runs/pile_primitive_gaussian --scene pile --seed 1000000 --rounds 100 --seed-blocks 2 \
  --planner ranet-dense --depth-noise gaussian
ev docs/default/runs/packed_primitive_gaussian --scene packed --seed 1000000 --rounds 100 --seed-blocks 2 \
  --planner ranet-dense --depth-noise gaussian
# a second seed set of the held-out `pile` (ranet ran it in round 8: docs/relabel/runs_shipped_more), run beside
# the cells above with one worker
ev docs/default/runs_more/pile_heldout --scene pile --families held-out --seed 2000300 --rounds 300 \
  --planner ranet-dense
# round 11: `ranet` with the same noise on the same seeds (is the grid more noise-sensitive than ranet's candidates?)
ev docs/default/runs_ranet/pile_primitive_gaussian --scene pile --seed 1000000 --rounds 100 --seed-blocks 2 \
  --planner ranet --depth-noise gaussian
ev docs/default/runs_ranet/packed_primitive_gaussian --scene packed --seed 1000000 --rounds 100 --seed-blocks 2 \
  --planner ranet --depth-noise gaussian
