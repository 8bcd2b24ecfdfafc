#!/usr/bin/env bash
# The robust critic (issue 25, round 11): the critic learns how many of a grasp's moved re-tries hold, not only
# whether it held once. Mine the default planner's (ranet-dense's) own top candidates with 5 moved re-tries each,
# fine-tune the shipped critic on them, and measure the executed AUC by the closed loop. Datasets in data/ (never
# committed), runs in runs/robust/, committed figures in docs/robust/.
# Usage: bash docs/robust/run.sh <step> [workers]     steps: mine train eval judge
#   judge: docs/judge/replay.py re-runs round 10's 300 rounds (seeds 2000000...) and scores each executed grasp with
#   the shipped and the robust critic as well (the loop chose with the shipped one)
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: mine train eval judge}
W=${2:-2}
PY=${PY:-.venv/bin/python}
NET=ranet/weights/ranet_rgbd.safetensors
case $STEP in
  mine)  # ranet-dense's top 16 per state, each re-tried 5 times moved up to 2 mm / 3 deg; a lighter sampler
    exec $PY -m pipelines.make_dataset --out data/critic_r6 --scenes "${SCENES:-300}" --seed 1300000 \
        --scene-types pile,packed,clutter --objects-per-scene 3-8 --families seen,random --states 4 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --trial-lift-s 0.75 --centres 2 --angles 2 --repeats 5 --mine-planner ranet-dense \
        --checkpoint $NET --critic ranet/weights/critic.safetensors ;;
  train)  # fine-tune the shipped critic on the re-tried round and the last two critic rounds (binary targets)
    exec $PY -m pipelines.train_critic --dataset data/critic_r6 ${MORE:---dataset data/critic_r5 --dataset data/critic_r4} \
        --init ranet/weights/critic.safetensors --epochs "${EPOCHS:-4}" --lr "${LR:-1e-3}" \
        --select "${SELECT:-val_auc_retried}" --out "${OUTDIR:-runs/robust/r1}" --test data/fam/held_out ;;
  eval)  # the held-out pile on both seed sets of round 10 and the held-out packed, the default planner with critic
        # $CRITIC (the committed pile runs were made with runs/robust/r1, which train writes: the same bytes as the
        # candidate)
    CRITIC=${CRITIC:-ranet/weights/candidates/critic_robust.safetensors}
    RUNS=${RUNS:-docs/robust/runs}
    for s in 2000000 2000300; do
      mkdir -p "$RUNS/pile_heldout_$s"
      $PY -m pipelines.evaluate --scene pile --families held-out --seed $s --rounds "${ROUNDS:-300}" \
          --planner ranet-dense --checkpoint $NET --critic "$CRITIC" --collision-check observed --workers "$W" \
          --resume --out "$RUNS/pile_heldout_$s"
    done
    mkdir -p "$RUNS/packed_heldout_2000000"
    $PY -m pipelines.evaluate --scene packed --families held-out --seed 2000000 --rounds "${PACKED_ROUNDS:-200}" \
        --planner ranet-dense --checkpoint $NET --critic "$CRITIC" --collision-check observed --workers "$W" \
        --resume --out "$RUNS/packed_heldout_2000000" ;;
  judge)
    for span in 0:150 150:300; do
      $PY docs/judge/replay.py run docs/dense/runs/pile_heldout "runs/robust/judge_${span/:/_}.json" $span \
          shipped=ranet/weights/critic.safetensors robust=ranet/weights/candidates/critic_robust.safetensors &
    done
    wait
    $PY docs/judge/replay.py summary docs/robust/judges_all_pile_heldout.json runs/robust/judge_0_150.json \
        runs/robust/judge_150_300.json ;;
  *) echo "unknown step $STEP; choose one of mine train eval judge" >&2; exit 2 ;;
esac
