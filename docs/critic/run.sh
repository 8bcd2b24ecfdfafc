#!/usr/bin/env bash
# The grasp critic (issue 25): train it on round 3's trial outcomes, mine its own top choices, fine-tune, and
# decide by the closed loop. Every step is resumable or short; datasets in data/ (never committed), runs in
# runs/critic/, the committed figures in docs/critic/.
# Usage: bash docs/critic/run.sh <step> [workers]     steps: train1 mine1 train2 mine2 train3 mine3 train4 mine4 train5 train6 mine5 train7 eval
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: train1 mine1 train2 mine2 train3 mine3 train4 mine4 train5 train6 mine5 train7 eval}
W=${2:-2}
PY=${PY:-.venv/bin/python}
NET=ranet/weights/ranet_rgbd.safetensors  # the shipped network: the critic orders its candidates
case $STEP in
  train1)  # round 3's 350,125 trial labels (docs/engine/run.sh mine3); a tenth, object-wise, validates
    exec $PY -m pipelines.train_critic --dataset data/engine3 --epochs 10 --out runs/critic/c1 \
        --test data/fam/held_out ;;
  mine1)  # the critic's own top 16 of the shipped network's candidates, then the sampler's, 3 states a scene
    exec $PY -m pipelines.make_dataset --out data/critic_r1 --scenes "${SCENES:-700}" --seed 700000 \
        --scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 3 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --checkpoint $NET --critic "${MINER:-runs/critic/c1e5}" ;;
  train2)  # fine-tune round 1's critic on both: its own mistakes are the new negatives
    exec $PY -m pipelines.train_critic --dataset data/engine3 --dataset data/critic_r1 --init runs/critic/c1 \
        --epochs "${EPOCHS:-4}" --lr 1e-3 --out runs/critic/c2 --test data/fam/held_out ;;
  mine2)  # round 2 of the critic's own choices: the shipped critic (2) picks, new seeds
    exec $PY -m pipelines.make_dataset --out data/critic_r2 --scenes "${SCENES:-400}" --seed 800000 \
        --scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 3 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --checkpoint $NET --critic "${MINER:-ranet/weights/critic.safetensors}" ;;
  train3)  # fine-tune the shipped critic on all three
    exec $PY -m pipelines.train_critic --dataset data/engine3 --dataset data/critic_r1 --dataset data/critic_r2 \
        --init ranet/weights/critic.safetensors --epochs "${EPOCHS:-3}" --lr 1e-3 --out runs/critic/c3 \
        --test data/fam/held_out ;;
  mine3)  # round 3 of the critic's own choices, at the protocol's 12 mm grasp depth and with the arm's lift timing
    exec $PY -m pipelines.make_dataset --out data/critic_r3 --scenes "${SCENES:-400}" --seed 900000 \
        --scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 3 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --trial-lift-s 0.75 --checkpoint $NET --critic "${MINER:-ranet/weights/critic.safetensors}" ;;
  train4)  # fine-tune the shipped critic on round 3's 12 mm labels and the $MORE datasets (round 7: critic rounds 1, 2)
    exec $PY -m pipelines.train_critic --dataset data/critic_r3 ${MORE:-} --init ranet/weights/critic.safetensors \
        --epochs "${EPOCHS:-3}" --lr "${LR:-1e-3}" --out "${OUTDIR:-runs/critic/c4}" --test data/fam/held_out ;;
  mine4)  # round 4: critic 4 picks, 5 states a scene (the last objects of a pile are where the loop misses most)
    exec $PY -m pipelines.make_dataset --out data/critic_r4 --scenes "${SCENES:-300}" --seed 1100000 \
        --scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 5 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --trial-lift-s 0.75 --checkpoint $NET --critic "${MINER:-ranet/weights/candidates/critic_c4.safetensors}" ;;
  train5)  # fine-tune critic 4 on both 12 mm rounds and rounds 1-2
    exec $PY -m pipelines.train_critic --dataset data/critic_r4 --dataset data/critic_r3 --dataset data/critic_r2 \
        --dataset data/critic_r1 --init ranet/weights/candidates/critic_c4.safetensors --epochs "${EPOCHS:-3}" \
        --lr "${LR:-1e-3}" --out runs/critic/c5 --test data/fam/held_out ;;
  train6)  # round 8: critic 5 gains the context channel (the depth over 192 px, 30 cm: the whole of a long tool)
    exec $PY -m pipelines.train_critic --dataset data/critic_r4 --dataset data/critic_r3 --dataset data/critic_r2 \
        --dataset data/critic_r1 --init "${INIT:-ranet/weights/candidates/critic_c5.safetensors}" \
        --context-px "${CONTEXT_PX:-192}" --epochs "${EPOCHS:-4}" --lr "${LR:-1e-3}" --out "${OUTDIR:-runs/critic/c6}" \
        --test data/fam/held_out ;;
  mine5)  # round 5: critic 6 (the context critic) picks, 5 states a scene
    exec $PY -m pipelines.make_dataset --out data/critic_r5 --scenes "${SCENES:-300}" --seed 1200000 \
        --scene-types pile,packed,clutter --objects-per-scene 1-8 --families seen,random --states 5 \
        --randomize lights,table,camera,intrinsics --workers "$W" --mine-top 16 --trial-physics fast \
        --trial-lift-s 0.75 --checkpoint $NET --critic "${MINER:-ranet/weights/candidates/critic_c6.safetensors}" ;;
  train7)  # fine-tune critic 6 on round 5's picks and rounds 1-4
    exec $PY -m pipelines.train_critic --dataset data/critic_r5 --dataset data/critic_r4 --dataset data/critic_r3 \
        --dataset data/critic_r2 --dataset data/critic_r1 --init ranet/weights/candidates/critic_c6.safetensors \
        --epochs "${EPOCHS:-3}" --lr "${LR:-1e-3}" --out "${OUTDIR:-runs/critic/c7}" --test data/fam/held_out ;;
  eval)  # CRITIC=none: the network's own order. The shipped network's cells on this machine are
        # docs/engine/runs3_shipped (same seeds, same rule)
    CRITIC=${CRITIC:-ranet/weights/critic.safetensors}
    RUNS=${RUNS:-docs/critic/runs}
    CK=${CK:-$NET}
    CELLS=${CELLS:-pile_heldout packed_heldout pile_primitive packed_primitive single}
    ev() { local name=$1; shift; [[ " $CELLS " == *" $name "* ]] || return 0; mkdir -p "$RUNS/$name"
           $PY -m pipelines.evaluate "$@" --checkpoint "$CK" --critic "$CRITIC" --planner ranet \
               --collision-check observed --workers "$W" --out "$RUNS/$name" --resume; }
    ev pile_heldout --scene pile --families held-out --seed 2000000 --rounds 300
    ev packed_heldout --scene packed --families held-out --seed 2000000 --rounds 200
    ev pile_primitive --scene pile --seed 1000000 --rounds 100 --seed-blocks 2
    ev packed_primitive --scene packed --seed 1000000 --rounds 100 --seed-blocks 2
    ev single --scene single --seed 100000 --rounds "${SINGLE_ROUNDS:-1000}" ;;
  *) echo "unknown step $STEP; choose one of train1 mine1 train2 mine2 train3 mine3 train4 mine4 train5 train6 mine5 train7 eval" >&2; exit 2 ;;
esac
