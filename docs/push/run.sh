#!/usr/bin/env bash
# How the twin's object moves in its trials (issue 25, round 18): the plain twin check of round 17's attempts (the
# first 200 rounds of each of round 16's sets, the default loop) again, now also measuring, over the same 7 trials,
# how far the descent and the closing fingers pushed the object before it was held (twin_push_mm) and how far it
# turned in the pads during the lift and hold (twin_turn_deg). The trials' physics is unchanged: held and slip equal
# docs/views/rows_plain's on every attempt. Rows in docs/push/rows, calibrators and figures in docs/push/.
# Then the same check on a twin whose other objects are free bodies that the target and the hand push
# (TwinConfig(neighbours="free"); the round-15 ablation on the true state found static neighbours cost the arm's check
# 0.06-0.12 of AUC): rows in docs/push/rows_free.
# Round 18b: the same on all 300 rounds of each set (extend, fit300, score300).
# Usage: bash docs/push/run.sh <step>     steps: run store free fit score extend fit300 score300
#   run:   seen and held-out B from round 16's stored observations (data/armlabels/<set>, docs/twin/score.py), held-out
#          by re-running its rounds (docs/views/run.py --views 0: the same attempts)
#   store: held-out's rounds again with their observations stored (data/armlabels/heldout; the rows must equal round 16's)
#   free:  the free neighbours' twin check of the same attempts, from the stored observations -> docs/push/rows_free
#   fit:   on the seen rows only: round 14's calibrator 2 (both judges, the previous grasp, the twin, the slip) and 3
#          (the critic's P, the twin, the slip), each with the push and the turn added -> docs/push/fit_<judges|physical>.json
#          (declared before any held-out row was scored), and the same two on the free neighbours' twin ->
#          docs/push/fit_free_<judges|physical>.json (declared before any free neighbours' row was scored).
#   score: each one's AUC (95 % interval over rounds) on seen, held-out, held-out B and both -> docs/push/score_*.json
#   extend:   the other 100 rounds of each set: held-out's observations stored (rounds 200-299; the rows must equal
#             round 16's), then both twins' checks of them -> docs/push/rows*/<set>.extra*.jsonl
#   fit300:   the same four calibrators fitted on all 300 seen rounds -> docs/push/fit300_[free_]<judges|physical>.json
#             (declared before any of the extra rows was scored)
#   score300: their AUCs on all 300 rounds of each set -> docs/push/score300_*.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: run store free fit score extend fit300 score300}
PY=${PY:-.venv/bin/python}
R=${ROUNDS:-200}
P=docs/push
CALIB=docs/armlabels/rows
# fits N / scores N: the four calibrators fitted on the seen rows, and their AUCs; N "": the first 200 rounds of each
# set (fit_*, score_*), N 300: all 300 (the .extra rows too; fit300_*, score300_*)
fits() {
  for t in "" free_; do
    D=$P/rows$([ -n "$t" ] && echo _free || true)
    T=$D/seen.jsonl$([ -n "$1" ] && echo ",$D/seen.extra.jsonl" || true)
    $PY docs/calib/collect.py fit $P/fit$1_${t}judges.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
        --features judge,previous_failed,twin,twin_slip,twin_push,twin_turn --judge robust+c7
    $PY docs/calib/collect.py fit $P/fit$1_${t}physical.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
        --features quality,twin,twin_slip,twin_push,twin_turn
  done
}
scores() {
  for t in "" free_; do
    D=$P/rows$([ -n "$t" ] && echo _free || true)
    S=$D/seen.jsonl B=$D/heldoutB.jsonl A=$(ls $D/heldout.part*.jsonl | paste -sd,)
    if [ -n "$1" ]; then
      S=$S,$D/seen.extra.jsonl B=$B,$D/heldoutB.extra.jsonl A=$A,$(ls $D/heldout.extra.part*.jsonl | paste -sd,)
    fi
    SETS=("seen+$S=$CALIB/seen.part0.jsonl" "held-out+$A=$CALIB/heldout.part0.jsonl"
          "held-out B+$B=$CALIB/heldoutB.part0.jsonl"
          "both held-out sets+$A,$B=$CALIB/heldout.part0.jsonl,$CALIB/heldoutB.part0.jsonl")
    for c in judges physical; do
      $PY docs/calib/collect.py score $P/score$1_${t}$c.json $P/fit$1_${t}$c.json --ci --twin-rounds "${SETS[@]}"
    done
  done
}
case $STEP in
  run)
    mkdir -p $P/rows
    for s in seen heldoutB; do
      $PY docs/twin/score.py data/armlabels/$s $P/rows/$s.jsonl --seeds-of docs/views/rows_plain/$s.jsonl &
    done
    wait
    for k in 0 1; do $PY docs/views/run.py heldout $P/rows/heldout.part$k.jsonl --rounds "$R" --views 0 --part $k/2 & done
    wait ;;
  store)
    mkdir -p runs/push
    for k in 0 1; do
      $PY docs/calib/collect.py collect runs/push/heldout_store.part$k.jsonl --families held-out --first 2000000 \
          --rounds "$R" --part $k/2 --store data/armlabels/heldout &
    done
    wait
    $PY docs/push/same_rows.py runs/push/heldout_store.part0.jsonl,runs/push/heldout_store.part1.jsonl \
        $CALIB/heldout.part0.jsonl ;;
  free)
    mkdir -p $P/rows_free
    for s in seen heldoutB; do
      $PY docs/twin/score.py data/armlabels/$s $P/rows_free/$s.jsonl --neighbours free \
          --seeds-of docs/views/rows_plain/$s.jsonl &
    done
    wait
    for k in 0 1; do
      $PY docs/twin/score.py data/armlabels/heldout $P/rows_free/heldout.part$k.jsonl --neighbours free --part $k/2 &
    done
    wait ;;
  fit) fits "" ;;
  score) scores "" ;;
  extend)
    for k in 0 1; do
      $PY docs/calib/collect.py collect runs/push/heldout_store.part$k.jsonl --families held-out --first 2000000 \
          --rounds 300 --part $k/2 --store data/armlabels/heldout &
    done
    wait
    $PY docs/push/same_rows.py runs/push/heldout_store.part0.jsonl,runs/push/heldout_store.part1.jsonl \
        $CALIB/heldout.part0.jsonl
    for t in static free; do
      D=$P/rows$([ $t = free ] && echo _free || true)
      $PY docs/twin/score.py data/armlabels/seen $D/seen.extra.jsonl --neighbours $t --seeds 3000200:3000300 &
      $PY docs/twin/score.py data/armlabels/heldoutB $D/heldoutB.extra.jsonl --neighbours $t --seeds 2000500:2000600 &
      wait
      for k in 0 1; do
        $PY docs/twin/score.py data/armlabels/heldout $D/heldout.extra.part$k.jsonl --neighbours $t \
            --seeds 2000200:2000300 --part $k/2 &
      done
      wait
    done ;;
  fit300) fits 300 ;;
  score300) scores 300 ;;
  *) echo "unknown step $STEP; choose one of run store free fit score extend fit300 score300" >&2; exit 2 ;;
esac
