#!/usr/bin/env bash
# Issue 24's re-measurement under the honest rules: every cell with the network under the observed collision
# check, the same under the simulator's check (the earlier rule), and the ranet-lookahead ceiling, on the same
# seeds. The sim-oracle ceiling is not re-run: it reads the simulator by definition, so the rule change leaves
# it alone; its committed runs on the same seeds are used (pipelines/study/figures.py: SIM_ORACLE).
# Resumable (evaluate --resume); summaries land in docs/honest/runs/<cell>/.
# Usage: bash docs/honest/measure.sh [workers]
set -euo pipefail
cd "$(dirname "$0")/../.."
W=${1:-2}
PY=${PY:-.venv/bin/python}
OUT=docs/honest/runs
ev() {  # name, then evaluate's flags
  local name=$1; shift
  mkdir -p "$OUT/$name"
  $PY -m pipelines.evaluate "$@" --workers "$W" --out "$OUT/$name" --resume
}
cells=(
  "pile_primitive|--scene pile --seed 1000000 --rounds 100 --seed-blocks 2"
  "packed_primitive|--scene packed --seed 1000000 --rounds 100 --seed-blocks 2"
  "single|--scene single --seed 100000 --rounds 500"
  "pile_heldout|--scene pile --families held-out --seed 2000000 --rounds 300"
  "packed_heldout|--scene packed --families held-out --seed 2000000 --rounds 200"
)
# most informative first (the observed rule everywhere, then the held-out pile's ceiling and the rule A/B)
order=(
  "pile_primitive ranet_observed" "packed_primitive ranet_observed" "single ranet_observed"
  "pile_heldout ranet_observed" "packed_heldout ranet_observed"
  "pile_primitive ranet-lookahead" "packed_primitive ranet-lookahead" "pile_heldout ranet-lookahead"
  "pile_primitive ranet_simulator" "pile_heldout ranet_simulator"
  "packed_heldout ranet-lookahead" "single ranet-lookahead"
  "packed_primitive ranet_simulator" "single ranet_simulator" "packed_heldout ranet_simulator"
)
declare -A planner=(
  [ranet_observed]="--planner ranet --collision-check observed" [ranet-lookahead]="--planner ranet-lookahead"
  [ranet_simulator]="--planner ranet --collision-check simulator"
)
declare -A flags
for cell in "${cells[@]}"; do flags[${cell%%|*}]=${cell#*|}; done
for item in "${order[@]}"; do
  read -r name run <<< "$item"
  # shellcheck disable=SC2086
  ev "${name}_${run}" ${flags[$name]} ${planner[$run]}
done
# the paper-table study's closed-loop column under the honest rule: RANET trained on the seen families
# (the candidate) and the two baselines, held-out pile, 300 rounds
for ck in baselines/ggcnn2_fam baselines/grconvnet_fam candidates/ranet_rgbd_fam; do
  ev "pile_heldout_$(basename $ck)_observed" --scene pile --families held-out --seed 2000000 --rounds 300 \
    --planner ranet --checkpoint "ranet/weights/$ck.safetensors" --collision-check observed
done
