#!/usr/bin/env bash
# How the twin's object moves in its trials (issue 25, round 18): the plain twin check of round 17's attempts (the
# first 200 rounds of each of round 16's sets, the default loop) again, now also measuring, over the same 7 trials,
# how far the descent and the closing fingers pushed the object before it was held (twin_push_mm) and how far it
# turned in the pads during the lift and hold (twin_turn_deg). The trials' physics is unchanged: held and slip equal
# docs/views/rows_plain's on every attempt. Rows in docs/push/rows, calibrators and figures in docs/push/.
# Usage: bash docs/push/run.sh <step>     steps: run fit score
#   run:   seen and held-out B from round 16's stored observations (data/armlabels/<set>, docs/twin/score.py), held-out
#          by re-running its rounds (docs/views/run.py --views 0: the same attempts)
#   fit:   on the seen rows only: round 14's calibrator 2 (both judges, the previous grasp, the twin, the slip) and 3
#          (the critic's P, the twin, the slip), each with the push and the turn added -> docs/push/fit_<judges|physical>.json.
#          These two were declared before any held-out row was scored.
#   score: each one's AUC (95 % interval over rounds) on seen, held-out, held-out B and both -> docs/push/score_*.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: run fit score}
PY=${PY:-.venv/bin/python}
R=${ROUNDS:-200}
P=docs/push
CALIB=docs/armlabels/rows
case $STEP in
  run)
    mkdir -p $P/rows
    for s in seen heldoutB; do
      $PY docs/twin/score.py data/armlabels/$s $P/rows/$s.jsonl --seeds-of docs/views/rows_plain/$s.jsonl &
    done
    wait
    for k in 0 1; do $PY docs/views/run.py heldout $P/rows/heldout.part$k.jsonl --rounds "$R" --views 0 --part $k/2 & done
    wait ;;
  fit)
    $PY docs/calib/collect.py fit $P/fit_judges.json $CALIB/seen.part0.jsonl --twin $P/rows/seen.jsonl --twin-rounds \
        --features judge,previous_failed,twin,twin_slip,twin_push,twin_turn --judge robust+c7
    $PY docs/calib/collect.py fit $P/fit_physical.json $CALIB/seen.part0.jsonl --twin $P/rows/seen.jsonl --twin-rounds \
        --features quality,twin,twin_slip,twin_push,twin_turn ;;
  score)
    A=$(ls $P/rows/heldout.part*.jsonl | paste -sd,)
    SETS=("seen+$P/rows/seen.jsonl=$CALIB/seen.part0.jsonl" "held-out+$A=$CALIB/heldout.part0.jsonl"
          "held-out B+$P/rows/heldoutB.jsonl=$CALIB/heldoutB.part0.jsonl"
          "both held-out sets+$A,$P/rows/heldoutB.jsonl=$CALIB/heldout.part0.jsonl,$CALIB/heldoutB.part0.jsonl")
    for c in judges physical; do
      $PY docs/calib/collect.py score $P/score_$c.json $P/fit_$c.json --ci --twin-rounds "${SETS[@]}"
    done ;;
  *) echo "unknown step $STEP; choose one of run fit score" >&2; exit 2 ;;
esac
