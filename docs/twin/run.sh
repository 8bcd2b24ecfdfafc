#!/usr/bin/env bash
# The twin check (issue 25, round 13): each executed grasp tried again on a twin built from the depth image alone
# (pipelines/picking/planners/twin.py), its share of held trials a feature of the calibrator, fitted on the seen
# families' attempts only and scored on the held-out ones. Rows: round 12's docs/calib/rows/ (the same rounds,
# re-run here to keep what the robot saw); twin checks in docs/twin/rows/; observations in data/twin/ (not committed).
# Usage: bash docs/twin/run.sh <step>     steps: collect score fit auc
#   collect: re-run round 12's 300 + 300 rounds (seen pile seeds 3000000..., held-out pile seeds 2000000...) with
#            docs/calib/collect.py --store data/twin/<set>: the same attempts, and each one's depth image (resumable)
#   score:   the twin check of every stored attempt -> docs/twin/rows/<set>.jsonl (a process per set, resumable)
#   fit:     round 12's forward selection on the seen rows, the twin check among the features -> docs/twin/fit.json
#            (the calibrator it chose; it left the twin out, so no candidate calibrator is written to ranet/weights)
#   auc:     the AUC of each score on the seen and the held-out attempts -> docs/twin/score.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: collect score fit auc}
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
  score)
    mkdir -p $TWIN
    for s in seen heldout; do $PY docs/twin/score.py data/twin/$s $TWIN/$s.jsonl & done
    wait ;;
  fit)
    exec $PY docs/calib/collect.py fit $CAL $ROWS/seen_pile_*.jsonl --twin $TWIN/seen.jsonl ;;
  auc)
    exec $PY docs/calib/collect.py score docs/twin/score.json $CAL \
        "seen+$TWIN/seen.jsonl=$(ls $ROWS/seen_pile_*.jsonl | paste -sd,)" \
        "held-out+$TWIN/heldout.jsonl=$(ls $ROWS/heldout_pile_*.jsonl | paste -sd,)" ;;
esac
