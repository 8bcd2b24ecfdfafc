#!/usr/bin/env bash
# The twin check (issue 25, round 13): each executed grasp tried again on a twin built from the depth image alone
# (pipelines/picking/planners/twin.py), its share of held trials a feature of the calibrator, fitted on the seen
# families' attempts only and scored on the held-out ones. Rows: round 12's docs/calib/rows/ (the same rounds,
# re-run here to keep what the robot saw); twin checks in docs/twin/rows/; observations in data/twin/ (not committed).
# Round 14 adds how far the object slid in the twin's pads (twin_slip_mm in the same rows) as a feature.
# Usage: bash docs/twin/run.sh <step>
#   steps: collect score fit auc (round 13); collect-b score-b fit-slip auc-slip ceiling (round 14)
#   collect: re-run round 12's 300 + 300 rounds (seen pile seeds 3000000..., held-out pile seeds 2000000...) with
#            docs/calib/collect.py --store data/twin/<set>: the same attempts, and each one's depth image (resumable)
#   score:   the twin check of every stored attempt -> docs/twin/rows/<set>.jsonl (a process per set, resumable)
#   fit:     round 12's forward selection on the seen rows, the twin check among the features -> docs/twin/fit.json
#            (the calibrator it chose; it left the twin out, so no candidate calibrator is written to ranet/weights)
#   auc:     the AUC of each score on the seen and the held-out attempts -> docs/twin/score.json
#   collect-b, score-b: 300 fresh rounds of the held-out pile (seeds 2000300..., no fit or choice saw them) and their
#            twin checks -> docs/calib/rows/heldout_pile_2000300.*.jsonl, docs/twin/rows/heldoutB.jsonl
#   fit-slip: the selection with the slip among the features -> docs/twin/fit_slip.json; and two sets fitted without
#            selection -> docs/twin/fit_slip_judges.json, fit_slip_physical.json, and the selection without the
#            judges -> docs/twin/fit_slip_nojudge.json (see below)
#   auc-slip: the AUC of each score and of those four calibrators, with its 95 % interval over rounds, on seen,
#            held-out, held-out B and both held-out sets together -> docs/twin/score_slip*.json
#   ceiling: the same checks on the true state before each executed grasp of the rounds with a miss (privileged;
#            docs/twin/ceiling.py, resumable) -> docs/twin/ceiling/<set>.jsonl, docs/twin/ceiling.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: collect score fit auc collect-b score-b fit-slip auc-slip ceiling}
PY=${PY:-.venv/bin/python}
ROWS=docs/calib/rows
TWIN=docs/twin/rows
CAL=docs/twin/fit.json
case $STEP in
  collect)
    for k in 0 1; do
      $PY docs/calib/collect.py collect data/twin/seen.part$k.jsonl --families seen-household --first 3000000 \
          --rounds 300 --part $k/2 --store data/twin/seen &
      $PY docs/calib/collect.py collect data/twin/heldout.part$k.jsonl --families held-out --first 2000000 \
          --rounds 300 --part $k/2 --store data/twin/heldout &
    done
    wait ;;
  collect-b)
    for k in 0 1; do
      $PY docs/calib/collect.py collect $ROWS/heldout_pile_2000300.part$k.jsonl --families held-out --first 2000300 \
          --rounds 300 --part $k/2 --store data/twin/heldoutB &
    done
    wait ;;
  score)
    mkdir -p $TWIN
    for s in seen heldout; do $PY docs/twin/score.py data/twin/$s $TWIN/$s.jsonl & done
    wait ;;
  score-b)
    for k in 0 1; do $PY docs/twin/score.py data/twin/heldoutB $TWIN/heldoutB.part$k.jsonl --part $k/2 & done
    wait
    cat $TWIN/heldoutB.part0.jsonl $TWIN/heldoutB.part1.jsonl > $TWIN/heldoutB.jsonl
    cp $TWIN/heldoutB.part0.jsonl.settings.json $TWIN/heldoutB.jsonl.settings.json
    rm $TWIN/heldoutB.part[01].jsonl* ;;
  fit)
    exec $PY docs/calib/collect.py fit $CAL $ROWS/seen_pile_*.jsonl --twin $TWIN/seen.jsonl --exclude twin_slip ;;
  fit-slip)
    $PY docs/calib/collect.py fit docs/twin/fit_slip.json $ROWS/seen_pile_*.jsonl --twin $TWIN/seen.jsonl
    # two sets fitted without selection. Declared before any held-out score: the selection's set with both twin
    # features forced in. Declared after that one's held-out score, so confirmed on fresh held-out seeds (2000300...):
    # the physical checks and the choosing critic's P alone, no judge
    $PY docs/calib/collect.py fit docs/twin/fit_slip_judges.json $ROWS/seen_pile_*.jsonl --twin $TWIN/seen.jsonl \
        --features judge,previous_failed,twin,twin_slip --judge robust+c7
    $PY docs/calib/collect.py fit docs/twin/fit_slip_physical.json $ROWS/seen_pile_*.jsonl \
        --twin $TWIN/seen.jsonl --features quality,twin,twin_slip
    # and the selection without the judges (round 12: they rank new families worse), declared before held-out B
    exec $PY docs/calib/collect.py fit docs/twin/fit_slip_nojudge.json $ROWS/seen_pile_*.jsonl \
        --twin $TWIN/seen.jsonl --exclude judge ;;
  auc)
    exec $PY docs/calib/collect.py score docs/twin/score.json $CAL \
        "seen+$TWIN/seen.jsonl=$(ls $ROWS/seen_pile_*.jsonl | paste -sd,)" \
        "held-out+$TWIN/heldout.jsonl=$(ls $ROWS/heldout_pile_2000000.*.jsonl | paste -sd,)" ;;
  auc-slip)
    A=$(ls $ROWS/heldout_pile_2000000.*.jsonl | paste -sd,) B=$(ls $ROWS/heldout_pile_2000300.*.jsonl | paste -sd,)
    for c in slip slip_judges slip_physical slip_nojudge; do
      $PY docs/calib/collect.py score docs/twin/score_$c.json docs/twin/fit_$c.json --ci \
          "seen+$TWIN/seen.jsonl=$(ls $ROWS/seen_pile_*.jsonl | paste -sd,)" "held-out+$TWIN/heldout.jsonl=$A" \
          "held-out B+$TWIN/heldoutB.jsonl=$B" "both held-out sets+$TWIN/heldout.jsonl,$TWIN/heldoutB.jsonl=$A,$B"
    done ;;
  ceiling)
    for s in seen heldout; do $PY docs/twin/ceiling.py run $s docs/twin/ceiling/$s.jsonl & done
    wait
    exec $PY docs/twin/ceiling.py summary docs/twin/ceiling.json seen=docs/twin/ceiling/seen.jsonl \
        heldout=docs/twin/ceiling/heldout.jsonl --calibrator docs/twin/fit_slip_physical.json ;;
  *) echo "unknown step $STEP; choose one of collect score fit auc collect-b score-b fit-slip auc-slip ceiling" >&2
     exit 2 ;;
esac
