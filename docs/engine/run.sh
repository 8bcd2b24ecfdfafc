#!/usr/bin/env bash
# Issue 25's data engine, end to end: mine -> train -> mine with the new network -> retrain -> decide by the
# closed loop. Every step is resumable (make_dataset skips labelled scenes, train --resume, evaluate --resume);
# datasets land in data/engine/ (never committed), runs in runs/engine/, the figures in docs/engine/.
# Usage: bash docs/engine/run.sh <step> [workers]     steps: mine1 train1 mine2 train2 mine3 train3 eval
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: mine1 train1 mine2 train2 mine3 train3 eval}
W=${2:-2}
PY=${PY:-.venv/bin/python}
START=ranet/weights/candidates/ranet_rgbd_fam.safetensors  # the best network so far: round 1 mines with it
SCENES=${SCENES:-3000}  # an upper bound: a step is stopped when its CPU budget is spent, and resumes later
MIX="--scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 3
     --randomize lights,table,camera,intrinsics --workers $W"
TRAIN="--split object --epochs ${EPOCHS:-5} --batch-size 8 --lr 3e-4 --lr-schedule cosine --select-on quality_auc
       --patience 2 --seed 0"
case $STEP in
  mine1)  # the starting network's own top-8 candidates, then the sampler's, in up to 3 states of each scene
    # shellcheck disable=SC2086
    exec $PY -m pipelines.make_dataset --out data/engine/r1 --scenes "$SCENES" --seed 400000 $MIX --checkpoint $START ;;
  train1)
    # shellcheck disable=SC2086
    exec $PY -m pipelines.train --dataset data/engine/r1 --init $START $TRAIN --out runs/engine/m1 ;;
  mine2)  # round 2 mines with round 1's network
    # shellcheck disable=SC2086
    exec $PY -m pipelines.make_dataset --out data/engine/r2 --scenes "$SCENES" --seed 500000 $MIX \
        --checkpoint runs/engine/m1 ;;
  train2)  # retrain from the same start on both rounds' labels (data/engine reads as one dataset)
    # shellcheck disable=SC2086
    exec $PY -m pipelines.train --dataset data/engine --init $START $TRAIN --out runs/engine/m2 ;;
  mine3)  # round 3: round 2's network (the committed candidate) mines its top 16 per state, with the fast trials
    # (sleeping islands, early verdicts: python -m pipelines.bench_trials); a dataset of its own, >= 300,000 labels
    # shellcheck disable=SC2086
    exec $PY -m pipelines.make_dataset --out data/engine3 --scenes "$SCENES" --seed 600000 $MIX --mine-top 16 \
        --trial-physics fast --checkpoint ranet/weights/candidates/ranet_rgbd_engine.safetensors ;;
  train3)  # from round 2's network, on round 3's labels; a tenth of them (object-wise) validates
    # shellcheck disable=SC2086
    exec $PY -m pipelines.train --dataset data/engine3 --init ranet/weights/candidates/ranet_rgbd_engine.safetensors \
        $TRAIN --val-fraction 0.1 --out runs/engine/m3 ;;
  eval)  # the shipped network's cells are docs/honest/runs/*_ranet_observed: same seeds, same rule
    CK=${CK:-runs/engine/m2}
    RUNS=${RUNS:-docs/engine/runs}  # round 3's network: CK=runs/engine/m3 RUNS=docs/engine/runs3
    CELLS=${CELLS:-pile_heldout packed_heldout pile_primitive packed_primitive single}
    ev() { local name=$1; shift; [[ " $CELLS " == *" $name "* ]] || return 0; mkdir -p "$RUNS/$name"
           $PY -m pipelines.evaluate "$@" --checkpoint "$CK" --planner ranet --collision-check observed \
               --workers "$W" --out "$RUNS/$name" --resume; }
    ev pile_heldout --scene pile --families held-out --seed 2000000 --rounds 300
    ev packed_heldout --scene packed --families held-out --seed 2000000 --rounds 200
    ev pile_primitive --scene pile --seed 1000000 --rounds 100 --seed-blocks 2
    ev packed_primitive --scene packed --seed 1000000 --rounds 100 --seed-blocks 2
    ev single --scene single --seed 100000 --rounds 500 ;;
  *) echo "unknown step $STEP; choose one of mine1 train1 mine2 train2 mine3 train3 eval" >&2; exit 2 ;;
esac
