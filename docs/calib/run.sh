#!/usr/bin/env bash
# The grasp calibrator (issue 25, round 12): the quality the loop records is a logistic regression over what the
# plan knows about a grasp (the choosing critic's logit, a judge critic's logit, the grid, the plan's counts), fitted
# on the executed attempts of closed-loop rounds of the *seen* household and random families; the held-out families
# only score it. Rows in docs/calib/rows/ (one JSON line per executed attempt), runs in docs/calib/runs/.
# Usage: bash docs/calib/run.sh <step>     steps: collect fit score eval
#   collect: 300 rounds of the seen families' pile (seeds 3000000...) and of the held-out pile (seeds 2000000...,
#            round 10's run: the same rounds), 2 processes each (resumable)
#   fit:     forward selection of the features by cross-validated AUC on the seen rows; writes
#            ranet/weights/candidates/calibrator_seen.json (a candidate: ranet/weights/calibrator.json would be the
#            default of --calibrator)
#   score:   the AUC of each score on the seen and the held-out rows -> docs/calib/score.json
#   eval:    evaluate with that calibrator on the held-out pile (both seed sets): the same rounds as round 10's runs
#            (the order is the critic's), the quality recorded the calibrator's
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: collect fit score eval}
PY=${PY:-.venv/bin/python}
ROWS=docs/calib/rows
case $STEP in
  collect)
    for k in 0 1; do
      $PY docs/calib/collect.py collect $ROWS/seen_pile_3000000.part$k.jsonl --families seen-household \
          --first 3000000 --rounds "${ROUNDS:-300}" --part $k/2 &
      $PY docs/calib/collect.py collect $ROWS/heldout_pile_2000000.part$k.jsonl --families held-out \
          --first 2000000 --rounds "${ROUNDS:-300}" --part $k/2 &
    done
    wait ;;
  fit)
    exec $PY docs/calib/collect.py fit ranet/weights/candidates/calibrator_seen.json $ROWS/seen_pile_*.jsonl ;;
  score)
    exec $PY docs/calib/collect.py score docs/calib/score.json ranet/weights/candidates/calibrator_seen.json \
        "seen=$(ls $ROWS/seen_pile_*.jsonl | paste -sd,)" \
        "held-out=$(ls $ROWS/heldout_pile_2000000.*.jsonl | paste -sd,)" ;;
  eval)
    NET=ranet/weights/ranet_rgbd.safetensors
    for s in 2000000 2000300; do
      $PY -m pipelines.evaluate --scene pile --families held-out --seed $s --rounds "${PILE_ROUNDS:-300}" \
          --checkpoint $NET --collision-check observed --calibrator ranet/weights/candidates/calibrator_seen.json \
          --workers 2 --resume --out docs/calib/runs/pile_heldout_$s
    done ;;
  *) echo "unknown step $STEP; choose one of collect fit score eval" >&2; exit 2 ;;
esac
