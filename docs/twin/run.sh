#!/usr/bin/env bash
# The twin check (issue 25, round 13): each executed grasp tried again on a twin built from the depth image alone
# (pipelines/picking/planners/twin.py), its share of held trials a feature of the calibrator, fitted on the seen
# families' attempts only and scored on the held-out ones. Rows: round 12's docs/calib/rows/ (the same rounds,
# re-run here to keep what the robot saw); twin checks in docs/twin/rows/; observations in data/twin/ (not committed).
# Round 14 adds how far the object slid in the twin's pads (twin_slip_mm in the same rows) as a feature.
# Usage: bash docs/twin/run.sh <step>
#   steps: collect score fit auc (round 13); collect-b score-b fit-slip auc-slip ceiling (round 14); density choose
#          score-density hands (round 15)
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
#   density: round 15: the seen rows' twin checks again with lighter twins (density 150, 300, 450 kg/m^3; 600 so far)
#            -> docs/twin/rows_density/seen_d<D>.jsonl
#   choose:  calibrator 2's features (round 14, fit_slip_judges.json) fitted on the seen rows at each density; the
#            density with the best cross-validated AUC on the seen rows -> docs/twin/density.json (fits beside it)
#   score-density: the held-out and held-out B attempts' checks at that density, calibrator 2's features fitted on
#            the seen rows at it (docs/twin/fit_density.json), and the AUC of each score -> docs/twin/score_density.json
#   hands:   round 15: the same check with the arm itself as the hand (the twin's ArmTrials), on the true state and on
#            the twin, in the same rounds -> docs/twin/ceiling_arm/<set>.jsonl, docs/twin/rows_arm/<set>.jsonl, and
#            each hand's AUC on either state -> docs/twin/hands.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: collect score fit auc collect-b score-b fit-slip auc-slip ceiling density choose score-density hands}
PY=${PY:-.venv/bin/python}
ROWS=docs/calib/rows
TWIN=docs/twin/rows
TWIN_D=docs/twin/rows_density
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
  density)
    mkdir -p $TWIN_D
    for d in 150 300 450; do $PY docs/twin/score.py data/twin/seen $TWIN_D/seen_d$d.jsonl --density $d & done
    wait ;;
  choose)
    for d in 150 300 450 600; do
      f=$TWIN_D/seen_d$d.jsonl; [ $d = 600 ] && f=$TWIN/seen.jsonl
      $PY docs/calib/collect.py fit $TWIN_D/fit_seen_d$d.json $ROWS/seen_pile_*.jsonl --twin $f \
          --features judge,previous_failed,twin,twin_slip --judge robust+c7 > /dev/null
    done
    exec $PY - <<'PY'
import json
from pipelines.common.files import write_json_atomic
from ranet.provenance import provenance
cv = {d: json.load(open(f"docs/twin/rows_density/fit_seen_d{d}.json"))["cv_auc"] for d in (150, 300, 450, 600)}
best = max(cv, key=cv.get)
write_json_atomic("docs/twin/density.json", {"cv_auc_by_density": cv, "chosen": best, "rule": "the best 5-fold "
                  "cross-validated AUC on the seen rows of calibrator 2's features", "provenance": provenance()})
print(cv, "chosen", best)
PY
    ;;
  score-density)
    D=$($PY -c "import json; print(json.load(open('docs/twin/density.json'))['chosen'])")
    SEEN=$TWIN_D/seen_d$D.jsonl; [ "$D" = 600 ] && { echo "600 is round 14's density: nothing to score" >&2; exit 2; }
    for s in heldout heldoutB; do $PY docs/twin/score.py data/twin/$s $TWIN_D/${s}_d$D.jsonl --density $D & done
    wait
    $PY docs/calib/collect.py fit docs/twin/fit_density.json $ROWS/seen_pile_*.jsonl --twin $SEEN \
        --features judge,previous_failed,twin,twin_slip --judge robust+c7
    A=$(ls $ROWS/heldout_pile_2000000.*.jsonl | paste -sd,) B=$(ls $ROWS/heldout_pile_2000300.*.jsonl | paste -sd,)
    exec $PY docs/calib/collect.py score docs/twin/score_density.json docs/twin/fit_density.json --ci \
        "seen+$SEEN=$(ls $ROWS/seen_pile_*.jsonl | paste -sd,)" "held-out+$TWIN_D/heldout_d$D.jsonl=$A" \
        "held-out B+$TWIN_D/heldoutB_d$D.jsonl=$B" \
        "both held-out sets+$TWIN_D/heldout_d$D.jsonl,$TWIN_D/heldoutB_d$D.jsonl=$A,$B" ;;
  hands)
    mkdir -p docs/twin/ceiling_arm docs/twin/rows_arm
    for s in seen heldout; do $PY docs/twin/ceiling.py run $s docs/twin/ceiling_arm/$s.jsonl --hand arm & done
    wait
    for s in seen heldout; do
      $PY docs/twin/score.py data/twin/$s docs/twin/rows_arm/$s.jsonl --hand arm --seeds-of docs/twin/ceiling/$s.jsonl &
    done
    wait
    exec $PY docs/twin/ceiling.py hands docs/twin/hands.json \
        "seen=docs/twin/ceiling/seen.jsonl,docs/twin/ceiling_arm/seen.jsonl,docs/twin/rows_arm/seen.jsonl" \
        "heldout=docs/twin/ceiling/heldout.jsonl,docs/twin/ceiling_arm/heldout.jsonl,docs/twin/rows_arm/heldout.jsonl" ;;
  *) echo "unknown step $STEP; choose one of collect score fit auc collect-b score-b fit-slip auc-slip ceiling density choose score-density hands" >&2
     exit 2 ;;
esac
