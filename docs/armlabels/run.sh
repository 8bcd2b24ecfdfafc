#!/usr/bin/env bash
# The arm's own labels (issue 25, round 16): the critic learns from trials the arm itself makes (make_dataset
# --trial-hand arm: the loop's IK, straight descent, close, lift and hold), not the floating gripper's, on the
# default planner's own candidates (ranet-dense's top 16 per state) in the states a round goes through. Then its P
# judges the loop's executed attempts, collected on this machine with their observations (--store), beside the
# shipped critic's and the other judges'. Datasets and observations in data/ (never committed), runs in runs/arm/,
# committed rows and figures in docs/armlabels/.
# Usage: bash docs/armlabels/run.sh <step> [workers]     steps: mine train collect judge score fit
# (the committed rows were collected with workers 1: each set is one file, part0)
#   mine:    arm-labelled scenes of the seen and random families (pile, packed, clutter, 3-8 objects, 4 states),
#            seeds 1400000... -> data/critic_arm1 (resumable; SCENES scenes)
#   train:   the shipped critic fine-tuned on them (the AUC on an object-wise fifth chooses the epoch) -> runs/arm/c1
#   collect: the default loop's executed attempts: held-out pile (seeds 2000000..., and 2000300...), seen pile
#            (3000000...), 300 rounds each, a process per part, observations to data/armlabels/<set>
#            -> docs/armlabels/rows/<set>.part<k>.jsonl (resumable); the arm critic judges them as they are made
#   judge:   the arm critic's P of every stored attempt again, offline (the field "arm" of the same rows): for a
#            critic trained after the rows were collected (ARM=...); it gives the online judge's P to the bit
#   score:   the AUC of each P, with its 95 % interval over rounds, on seen, held-out and both held-out sets
#            -> docs/armlabels/score.json
#   fit:     a calibrator selected again on the seen rows (5-fold cross-validation over rounds) with the arm critic
#            among its judges -> docs/armlabels/fit.json, and its AUCs on the same sets -> docs/armlabels/score_fit.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: mine train collect judge score fit}
W=${2:-2}
PY=${PY:-.venv/bin/python}
NET=ranet/weights/ranet_rgbd.safetensors
ROWS=docs/armlabels/rows
ARM=${ARM:-ranet/weights/candidates/critic_arm.safetensors}  # train writes runs/arm/c1: the same bytes
JUDGES="robust=ranet/weights/candidates/critic_robust.safetensors,c7=ranet/weights/candidates/critic_c7.safetensors"
SETS="heldout:held-out:2000000 heldoutB:held-out:2000300 seen:seen-household:3000000"
case $STEP in
  mine)
    exec $PY -m pipelines.make_dataset --out data/critic_arm1 --scenes "${SCENES:-400}" --seed 1400000 \
        --scene-types pile,packed,clutter --objects-per-scene 3-8 --families seen,random --states 4 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --centres 1 --angles 2 \
        --mine-planner ranet-dense --checkpoint $NET --critic ranet/weights/critic.safetensors --trial-hand arm ;;
  train)
    exec $PY -m pipelines.train_critic --dataset data/critic_arm1 --init ranet/weights/critic.safetensors \
        --epochs "${EPOCHS:-6}" --lr "${LR:-5e-4}" --val-fraction 0.2 --threads 1 --out runs/arm/c1 ;;
  collect)
    mkdir -p $ROWS
    for set in $SETS; do
      IFS=: read -r name fam first <<< "$set"
      for k in $(seq 0 $((W - 1))); do
        $PY docs/calib/collect.py collect $ROWS/$name.part$k.jsonl --families $fam --first $first \
            --rounds "${ROUNDS:-300}" --part $k/$W --store data/armlabels/$name --judges "$JUDGES,arm=$ARM" &
      done
      wait
    done ;;
  judge)
    for set in $SETS; do
      name=${set%%:*}
      $PY docs/calib/collect.py judge data/armlabels/$name $ROWS/$name.part*.jsonl --judges "arm=$ARM" &
    done
    wait ;;
  score|fit)
    CAL=ranet/weights/candidates/calibrator_seen.json OUT=docs/armlabels/score.json
    if [ "$STEP" = fit ]; then
      $PY docs/calib/collect.py fit docs/armlabels/fit.json $ROWS/seen.part*.jsonl --judges "$JUDGES,arm=$ARM"
      CAL=docs/armlabels/fit.json OUT=docs/armlabels/score_fit.json
    fi
    exec $PY docs/calib/collect.py score $OUT $CAL \
        --ci --judges "$JUDGES,arm=$ARM" "seen=$(ls $ROWS/seen.part*.jsonl | paste -sd,)" \
        "held-out=$(ls $ROWS/heldout.part*.jsonl | paste -sd,)" \
        "held-out B=$(ls $ROWS/heldoutB.part*.jsonl | paste -sd,)" \
        "both held-out sets=$(ls $ROWS/heldout.part*.jsonl $ROWS/heldoutB.part*.jsonl | paste -sd,)" ;;
  *) echo "unknown step $STEP; choose one of mine train collect judge score fit" >&2; exit 2 ;;
esac
