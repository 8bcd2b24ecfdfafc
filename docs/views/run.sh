#!/usr/bin/env bash
# The twin carved by more looks (issue 25, round 17): before each executed grasp of round 16's rounds (the default
# loop; docs/armlabels/rows), four more depth images of the same moment (free cameras around the workspace at 45
# degrees, as a wrist camera would look) empty the twin's columns where they saw through them; the twin check then
# runs as round 14's. Rows in docs/views/rows (carved) and docs/views/rows_plain (the plain twin of the same
# attempts), calibrators and figures in docs/views/.
# Usage: bash docs/views/run.sh <step>     steps: run plain fit score
#   run:   the carved twin's check of every executed attempt of the first ROUNDS (200) rounds of held-out, held-out B
#          and seen (docs/views/run.py: re-runs each round, the same attempts; resumable)
#   plain: the plain twin's check of the same attempts (docs/twin/score.py on round 16's stored observations in
#          data/armlabels/<set> for held-out B and seen; held-out's were not stored: docs/views/run.py --views 0)
#   fit:   on the seen rows only, for each twin: round 14's calibrator 2 (both judges, the previous grasp, the twin, the
#          slip) and 3 (the critic's P, the twin, the slip) -> docs/views/fit_<twin>_<judges|physical>.json. These four
#          were declared before any held-out check was scored.
#   score: each one's AUC (95 % interval over rounds) on seen, held-out, held-out B and both -> docs/views/score_*.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: run plain fit score}
PY=${PY:-.venv/bin/python}
R=${ROUNDS:-200}
V=docs/views
CALIB=docs/armlabels/rows
case $STEP in
  run)
    $PY $V/run.py heldout $V/rows/heldout.jsonl --rounds "$R" &
    $PY $V/run.py heldoutB $V/rows/heldoutB.jsonl --rounds "$R" &
    wait
    for k in 0 1; do $PY $V/run.py seen $V/rows/seen.part$k.jsonl --rounds "$R" --part $k/2 & done
    wait ;;
  plain)
    mkdir -p $V/rows_plain
    $PY docs/twin/score.py data/armlabels/heldoutB $V/rows_plain/heldoutB.jsonl --seeds-of $V/rows/heldoutB.jsonl &
    cat $V/rows/seen.part*.jsonl > $V/rows_plain/.seen_seeds.jsonl
    $PY docs/twin/score.py data/armlabels/seen $V/rows_plain/seen.jsonl --seeds-of $V/rows_plain/.seen_seeds.jsonl &
    wait
    rm -f $V/rows_plain/.seen_seeds.jsonl
    for k in 0 1; do $PY $V/run.py heldout $V/rows_plain/heldout.part$k.jsonl --rounds "$R" --views 0 --part $k/2 & done
    wait ;;
  fit)
    for twin in carved plain; do
      T=$([ $twin = carved ] && ls $V/rows/seen*.jsonl | paste -sd, || echo $V/rows_plain/seen.jsonl)
      $PY docs/calib/collect.py fit $V/fit_${twin}_judges.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
          --features judge,previous_failed,twin,twin_slip --judge robust+c7
      $PY docs/calib/collect.py fit $V/fit_${twin}_physical.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
          --features quality,twin,twin_slip
    done ;;
  score)
    for twin in carved plain; do
      D=$([ $twin = carved ] && echo $V/rows || echo $V/rows_plain)
      S=$(ls $D/seen*.jsonl | paste -sd,)
      A=$(ls $D/heldout.jsonl $D/heldout.part*.jsonl 2> /dev/null | paste -sd, || true)
      SETS=("seen+$S=$CALIB/seen.part0.jsonl" "held-out+$A=$CALIB/heldout.part0.jsonl"
            "held-out B+$D/heldoutB.jsonl=$CALIB/heldoutB.part0.jsonl"
            "both held-out sets+$A,$D/heldoutB.jsonl=$CALIB/heldout.part0.jsonl,$CALIB/heldoutB.part0.jsonl")
      for c in judges physical; do
        $PY docs/calib/collect.py score $V/score_${twin}_$c.json $V/fit_${twin}_$c.json --ci --twin-rounds "${SETS[@]}"
      done
    done ;;
  *) echo "unknown step $STEP; choose one of run plain fit score" >&2; exit 2 ;;
esac
