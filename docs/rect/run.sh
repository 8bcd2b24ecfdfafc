#!/usr/bin/env bash
# The rectangle metric on dense test labels (issue 25, round 9). The test sets of rounds 6-8 (data/fam/held_out,
# data/seen_test) trial 4 centres x 4 angles per object, so most of an object carries no label and a good top grasp
# there counts as wrong. These are the same scenes (same seeds: scene i is built from Generator([seed, i]) before
# any candidate is drawn) labelled at the loop's grasp depth with 12 centres x 8 angles per object.
# Usage: bash docs/rect/run.sh <step> [workers]     steps: data score
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: data score}
W=${2:-2}
PY=${PY:-.venv/bin/python}
NET=ranet/weights/ranet_rgbd.safetensors
DENSE="--centres 12 --angles 8 --scene-types clutter,pile,packed --objects-per-scene 1-8 --randomize lights,table,camera"
case $STEP in
  data)  # family-wise: the held-out families (seed 5000, as data/fam/held_out); image-wise: seen (seed 9000)
    $PY -m pipelines.make_dataset --out data/rect/held_out_dense --families held-out --scenes 100 --seed 5000 \
        $DENSE --workers "$W"
    $PY -m pipelines.make_dataset --out data/rect/seen_dense --families seen --scenes 120 --seed 9000 \
        $DENSE --workers "$W" ;;
  score)  # CRITICS: name=critic pairs (default: the shipped critic and the candidates)
    CRITICS=${CRITICS:-"shipped=ranet/weights/critic.safetensors c6=ranet/weights/candidates/critic_c6.safetensors c7=ranet/weights/candidates/critic_c7.safetensors"}
    for pair in $CRITICS; do
      name=${pair%%=*}; critic=${pair#*=}
      $PY -m pipelines.detect --dataset data/rect/held_out_dense --split all --checkpoint $NET --critic "$critic" \
          --json "docs/rect/family_wise_$name.json"
      $PY -m pipelines.detect --dataset data/rect/seen_dense --split all --checkpoint $NET --critic "$critic" \
          --json "docs/rect/image_wise_$name.json"
    done ;;
  *) echo "unknown step $STEP; choose one of data score" >&2; exit 2 ;;
esac
