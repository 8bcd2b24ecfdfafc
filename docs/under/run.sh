#!/usr/bin/env bash
# How far a perfect picture of the hidden undersides could take the twin (issue 25, round 19; a privileged ceiling
# of any learned shape prior for the twin). Round 16's rounds (the default loop; docs/armlabels/rows) are re-run, the
# first 200 of each set: before each executed grasp the true scene is seen from under the table, through it
# (docs/under/run.py), and the round is stored with those looks (data/under/<set>, not committed; the attempts must
# end as round 16's). The twin of the loop's own depth image is then carved by them (docs/twin/score.py --under):
#   under:  the look at every object carves every column (the bottom envelope: what a 2.5D underside prior could
#           at best predict);
#   target: the look at the grasped object alone carves its columns (its own underside, even on top of another
#           object), the look at every object the others.
# The plain twin of the same attempts is round 18's (docs/push/rows, static neighbours).
# Round 19b: round 15 found that on the true state the arm's check ranks far better than the floating gripper's
# (0.952 against 0.766 on the held-out rounds with a miss), but not on the plain twin, whose shapes are wrong. So the
# same attempts are checked with the arm as the twin's hand (TwinConfig(hand="arm")), on the twin carved by the look
# at every object. (Declared with the plain twin too; that half was stopped for time before it had scored a held-out
# attempt, as round 15 had measured the arm on the plain twin: no better than the floating gripper.)
# Round 19c: the twin's columns have vertical sides, so the pads close on walls where a rounded object's side slopes.
# With the underside seen, a convex object is the convex hull of its surface points and their feet: the grasped
# object is made one convex hull (TwinConfig(columns="convex")), with its feet on the underside the look from under
# saw, and with its feet on the table (the plain twin's silhouette extruded) for comparison.
# Round 20: round 15's ablation on the true state found that static neighbours and the twin's mass each cost the arm's
# check 0.06-0.12 of AUC (35-41 attempts), and rounds 18-19 tried free neighbours with the floating gripper only and
# the arm with static neighbours only. So the same attempts are checked with the arm and free neighbours together
# (TwinConfig(hand="arm", neighbours="free")): on the plain twin of the depth image (arm_free_plain: a check a robot
# can make), and on the twin carved by the looks from under (the grasped object's own) with the grasped object's true
# mass (arm_free_target: privileged; what is left between it and the true state is the shape inside a column's tile,
# the neighbours' masses and the contact of box columns against the true surfaces). The rounds are stored again
# (round 19's data/under was not kept), now with the true mass of the object under each grasp.
# Round 21: between the true state (where the arm's check ranks well) and the privileged twin (where it does not), one
# thing at a time on the same held-out rounds with a miss (docs/under/hybrid.py): the other objects held still, the
# plain twin's mass, the grasped object as the privileged twin's columns among the true neighbours.
# Round 22: round 21's first 19 rounds (declared on them, before its summary) showed the grasped object's columns to
# be what costs the check (on the true state with the true neighbours, the privileged columns alone bring it down to
# the privileged twin's). Columns have vertical walls: pads
# closing on a rounded side below its widest point are pushed up and out of a real grasp, never of a twin's. So the
# grasped object's sides slope across tiles (columns="slope"), with each pixel's foot on the table or mirrored about
# the object's local top (underside="mirror"): deployable, no look from under. Round 22b: neither helped on the
# plain twin, so the mechanism is tested where round 21 found the cost: the true neighbours and mass, the grasped
# object's columns sloped, each pixel's foot on the underside its own look from under saw (privileged).
# Round 22c: the grasped object's whole top (no occlusion) did not help either. Round 23: the thin slab a free twin
# object stands on spans its footprint's bounding box and touched the fingers too: it could hold up a grasp that tilts
# (a tool held by its handle) where the true object swings out. It touches the table alone now (slab="table").
# Usage: bash docs/under/run.sh <step>     steps: run fit score arm fit-arm score-arm convex fit-convex score-convex
#                                                 physics fit-physics score-physics fine fine-summary
#                                                 hybrid hybrid-summary slope slope-summary sloped sloped-summary
#                                                 amodal amodal-summary slab slab-summary
#   run:   store the rounds with their looks, then both carved twins' checks -> docs/under/rows/<under|target>/
#   fit:   on the seen rows only, for each carved twin: round 14's calibrator 2 (both judges, the previous grasp, the
#          twin, the slip) and 3 (the critic's P, the twin, the slip) -> docs/under/fit_<twin>_<judges|physical>.json.
#          These four were declared before any held-out check was scored.
#   score: each one's AUC (95 % interval over rounds) on seen, held-out, held-out B and both -> docs/under/score_*.json
#   arm:       the arm's checks of the same attempts on the carved (under) twin -> docs/under/rows/arm_under/
#   fit-arm:   calibrators 2 and 3 on its seen rows -> docs/under/fit_arm_under_<judges|physical>.json (declared
#              before any of the arm's held-out checks was scored)
#   score-arm: their AUCs -> docs/under/score_arm_*.json
#   convex:       the floating gripper's checks of the same attempts with the grasped object one convex hull, its feet
#                 on the underside (convex_under) and on the table (convex_plain) -> docs/under/rows/convex_<under|plain>/
#   fit-convex:   calibrators 2 and 3 on each one's seen rows (declared before any of its held-out checks was scored)
#   score-convex: their AUCs -> docs/under/score_convex_*.json
#   physics:       store the rounds again (data/under, with the true masses), then the arm-and-free-neighbours checks
#                  of the same attempts, plain and carved with the true mass -> docs/under/rows/arm_free_<plain|target>/
#   fit-physics:   calibrators 2 and 3 on each one's seen rows -> docs/under/fit_arm_free_<twin>_<judges|physical>.json
#                  (declared before any of their held-out checks was scored)
#   score-physics: their AUCs -> docs/under/score_arm_free_*.json
#   fine:          round 20b: both of them again with columns of 1 px instead of 2 (TwinConfig(tile_px=1)), on the
#                  held-out rounds with a miss only (docs/under/rows/miss_rounds.jsonl, docs/under/fine.py seeds)
#                  -> docs/under/rows/fine_arm_free_<plain|target>/
#   fine-summary:  each one's AUC on those rounds' attempts at 1 px and at 2 px (paired) -> docs/under/fine.json
#                  (Needs physics's data/under; 1 px columns cost about 2.7x the CPU of 2 px.)
#   hybrid:        round 21 (docs/under/hybrid.py): on the same held-out rounds with a miss, the arm's check on the
#                  true state, with the other objects held still, with the plain twin's mass, and with the grasped
#                  object as the privileged twin's columns among the true neighbours -> docs/under/rows/hybrid_<world>/
#   hybrid-summary: their AUCs beside round 20's twins on the same attempts -> docs/under/hybrid.json
#   slope:         round 22: the arm and free neighbours on the plain twin with the grasped object's sides sloping
#                  across tiles (TwinConfig(columns="slope")), each pixel's foot on the table or at the mirror of its
#                  surface about the local top (underside="mirror": a prior, no look from under), on the same held-out
#                  rounds with a miss (stored again: data/under) -> docs/under/rows/slope_<table|mirror>/
#   slope-summary: their AUCs beside round 20's plain twin (2 px hull columns) on the same attempts
#                  -> docs/under/slope.json
#   sloped:        round 22b: as round 21's columns (the true neighbours, the grasped object's privileged columns,
#                  its true mass), the columns sloped, each pixel's foot where the look from under saw its underside
#                  (TwinConfig(columns="slope") with the look) -> docs/under/rows/hybrid_sloped/
#   sloped-summary: beside round 21's true state and columns -> docs/under/hybrid_sloped.json
#   amodal:        round 22c: as round 21's columns, built from the overhead camera's depth of the grasped object
#                  alone (its whole top, where other objects hid it too) -> docs/under/rows/hybrid_amodal/
#   amodal-summary: beside round 21's true state and columns -> docs/under/hybrid_amodal.json
#   slab:          round 23: the thin slab a free twin object stands on (its footprint's bounding box) touching the
#                  table alone: as round 21's columns world (-> docs/under/rows/hybrid_noslab/), and on the plain twin
#                  with the arm and free neighbours (-> docs/under/rows/slab_table/), on the same rounds
#   slab-summary:  beside round 21's true state and columns -> docs/under/hybrid_noslab.json; beside round 20's plain
#                  twin -> docs/under/slab.json
set -euo pipefail
cd "$(dirname "$0")/../.."
STEP=${1:?step: run fit score arm fit-arm score-arm convex fit-convex score-convex physics fit-physics score-physics fine fine-summary hybrid hybrid-summary slope slope-summary sloped sloped-summary amodal amodal-summary slab slab-summary}
PY=${PY:-.venv/bin/python}
R=${ROUNDS:-200}
U=docs/under
CALIB=docs/armlabels/rows
# lane SET PART: one core's share: the set's rounds stored, half of the seen rounds stored, the set checked on both
# carved twins, then (once the other lane has stored its half too) half of the seen rounds checked on both
lane() {
  $PY $U/run.py "$1" data/under/"$1" --rounds "$R"
  $PY $U/run.py seen data/under/seen --rounds "$R" --part "$2"/2
  for t in under target; do
    mkdir -p $U/rows/$t
    $PY docs/twin/score.py data/under/"$1" $U/rows/$t/"$1".jsonl --under $t
  done
  until [ "$(ls data/under/seen/*.npz 2> /dev/null | wc -l)" -ge "$R" ]; do sleep 20; done
  for t in under target; do
    $PY docs/twin/score.py data/under/seen $U/rows/$t/seen.part"$2".jsonl --under $t --part "$2"/2
  done
}
# checks SET PART NAME FLAGS TWIN...: docs/twin/score.py FLAGS on the set and on half of the seen rounds, for each
# TWIN (under: carved by the look at every object; target: and by the grasped object's own; plain: not carved)
# -> docs/under/rows/NAME_TWIN/
checks() {
  local set=$1 part=$2 name=$3 flags=$4
  shift 4
  for t in "$@"; do
    mkdir -p $U/rows/${name}_$t
    W=$([ "$t" != plain ] && echo "--under $t" || true)
    # shellcheck disable=SC2086  # FLAGS and W are lists of options
    $PY docs/twin/score.py data/under/"$set" $U/rows/${name}_$t/"$set".jsonl $flags $W
    # shellcheck disable=SC2086
    $PY docs/twin/score.py data/under/seen $U/rows/${name}_$t/seen.part"$part".jsonl $flags $W --part "$part"/2
  done
}
# store SET PART: the set's rounds stored, and half of the seen rounds, then wait for the other half
store() {
  $PY $U/run.py "$1" data/under/"$1" --rounds "$R" || return 1
  $PY $U/run.py seen data/under/seen --rounds "$R" --part "$2"/2 || return 1
  until [ "$(ls data/under/seen/*.npz 2> /dev/null | wc -l)" -ge "$R" ]; do sleep 20; done
}
# hybrids WORLDS: docs/under/hybrid.py's worlds (a comma list; empty: round 21's) on both held-out sets' rounds with a
# miss, one set a core, with physics's SIMD paths
hybrids() {
  export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2
  for set in heldout heldoutB; do
    $PY $U/hybrid.py run $set ${1:+--worlds "$1"} &
  done
  wait
}
# plains NAME FLAGS...: the plain twin (the arm and free neighbours) with FLAGS on both held-out sets' rounds with a
# miss, into rows/NAME, in the background (the caller waits)
plains() {
  local name=$1
  shift
  for set in heldout heldoutB; do
    NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2 $PY docs/twin/score.py data/under/$set \
        $U/rows/$name/$set.jsonl --hand arm --neighbours free "$@" --seeds-of $U/rows/miss_rounds.jsonl &
  done
}
# fits NAME...: calibrators 2 and 3 fitted on the seen rows of each docs/under/rows/NAME
fits() {
  for t in "$@"; do
    T=$(ls $U/rows/$t/seen.part*.jsonl | paste -sd,)
    $PY docs/calib/collect.py fit $U/fit_${t}_judges.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
        --features judge,previous_failed,twin,twin_slip --judge robust+c7
    $PY docs/calib/collect.py fit $U/fit_${t}_physical.json $CALIB/seen.part0.jsonl --twin "$T" --twin-rounds \
        --features quality,twin,twin_slip
  done
}
# scores NAME...: their AUCs on seen, held-out, held-out B and both
scores() {
  for t in "$@"; do
    D=$U/rows/$t
    S=$(ls $D/seen.part*.jsonl | paste -sd,)
    SETS=("seen+$S=$CALIB/seen.part0.jsonl" "held-out+$D/heldout.jsonl=$CALIB/heldout.part0.jsonl"
          "held-out B+$D/heldoutB.jsonl=$CALIB/heldoutB.part0.jsonl"
          "both held-out sets+$D/heldout.jsonl,$D/heldoutB.jsonl=$CALIB/heldout.part0.jsonl,$CALIB/heldoutB.part0.jsonl")
    for c in judges physical; do
      $PY docs/calib/collect.py score $U/score_${t}_$c.json $U/fit_${t}_$c.json --ci --twin-rounds "${SETS[@]}"
    done
  done
}
case $STEP in
  run)
    lane heldout 0 &
    lane heldoutB 1 &
    wait ;;
  fit) fits under target ;;
  score) scores under target ;;
  arm)
    checks heldout 0 arm "--hand arm" under &
    checks heldoutB 1 arm "--hand arm" under &
    wait ;;
  fit-arm) fits arm_under ;;
  score-arm) scores arm_under ;;
  convex)
    checks heldout 0 convex "--columns convex" under plain &
    checks heldoutB 1 convex "--columns convex" under plain &
    wait ;;
  fit-convex) fits convex_under convex_plain ;;
  score-convex) scores convex_under convex_plain ;;
  physics)
    # The rounds end as round 16's only with the same SIMD paths as the machines they were made on (AVX2): on a CPU
    # with AVX-512, numpy's AVX-512 kernels and the bf16 runtime change a few rounds (held-out 2000006 and held-out B
    # 2000303 differ without these; with them they are round 16's).
    export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2
    for p in "heldout 0" "heldoutB 1"; do
      # shellcheck disable=SC2086  # "SET PART"
      (store $p && checks $p arm_free "--hand arm --neighbours free" plain \
        && checks $p arm_free "--hand arm --neighbours free --true-mass" target) &
    done
    wait ;;
  fine)
    export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2  # as physics
    F="--hand arm --neighbours free --tile-px 1 --seeds-of $U/rows/miss_rounds.jsonl"
    for set in heldout heldoutB; do  # the held-out sets only (for time)
      mkdir -p $U/rows/fine_arm_free_plain $U/rows/fine_arm_free_target
      # shellcheck disable=SC2086  # F is a list of options
      ($PY docs/twin/score.py data/under/$set $U/rows/fine_arm_free_plain/$set.jsonl $F \
        && $PY docs/twin/score.py data/under/$set $U/rows/fine_arm_free_target/$set.jsonl $F --true-mass \
               --under target) &
    done
    wait ;;
  fine-summary) $PY $U/fine.py summary $U/fine.json ;;
  hybrid) hybrids "" ;;
  hybrid-summary) $PY $U/hybrid.py summary $U/hybrid.json ;;
  slope)
    export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2  # as physics
    M=$U/rows/miss_rounds.jsonl
    for set in heldout heldoutB; do
      ($PY $U/run.py $set data/under/$set --rounds "$R" --seeds-of $M
       for u in table mirror; do
         mkdir -p $U/rows/slope_$u
         $PY docs/twin/score.py data/under/$set $U/rows/slope_$u/$set.jsonl --hand arm --neighbours free \
             --columns slope --underside $u --seeds-of $M
       done) &
    done
    wait ;;
  sloped) hybrids sloped ;;
  sloped-summary) $PY $U/hybrid.py summary $U/hybrid_sloped.json --worlds true,columns,sloped ;;
  amodal) hybrids amodal ;;
  amodal-summary) $PY $U/hybrid.py summary $U/hybrid_amodal.json --worlds true,columns,amodal ;;
  slab)
    mkdir -p $U/rows/slab_table
    plains slab_table --slab table
    hybrids noslab
    wait ;;
  slab-summary)
    $PY $U/hybrid.py summary $U/hybrid_noslab.json --worlds true,columns,noslab
    $PY $U/fine.py paired $U/slab.json "the slab touching the table alone=slab_table" \
        "the plain twin (round 20: the arm and free neighbours)=arm_free_plain" ;;
  contacts)  # round 24a: how the pads touch the grasped object, on the true state and on its columns
    export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2  # as physics
    mkdir -p $U/rows/contacts
    for set in heldout heldoutB; do $PY $U/contacts.py run $set $U/rows/contacts/$set.jsonl & done
    wait ;;
  contacts-summary) $PY $U/contacts.py summary $U/contacts.json $U/rows/contacts/heldout.jsonl \
                        $U/rows/contacts/heldoutB.jsonl ;;
  parts)  # round 24b: the grasped object a few convex parts: privileged (round 21's world) and deployable
    mkdir -p $U/rows/parts_table $U/rows/parts_mirror
    for set in heldout heldoutB; do
      (for u in table mirror; do
         NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" ONEDNN_MAX_CPU_ISA=AVX2 $PY docs/twin/score.py data/under/$set \
             $U/rows/parts_$u/$set.jsonl --hand arm --neighbours free --columns parts --underside $u \
             --seeds-of $U/rows/miss_rounds.jsonl
       done) &
    done
    hybrids parts
    wait ;;
  parts-summary)
    $PY $U/hybrid.py summary $U/hybrid_parts.json --worlds true,columns,parts
    $PY $U/fine.py paired $U/parts.json "parts, feet on the table=parts_table" \
        "parts, the mirror underside=parts_mirror" \
        "the plain twin (round 20: the arm and free neighbours)=arm_free_plain" ;;
  inertia) hybrids twininertia,twincom,trueinertia ;;  # round 24c: the grasped object's mass distribution
  truemesh) hybrids truemesh ;;  # round 24d: the true shapes, collided as meshes
  truemesh-summary) $PY $U/hybrid.py summary $U/hybrid_truemesh.json --worlds true,truemesh,columns,parts ;;
  finer) hybrids boxes,partsamodal,parts3x,plainparts3x ;;  # rounds 24e-f: boxes, and the looks at 3x the pixels
  finer-summary) $PY $U/hybrid.py summary $U/hybrid_finer.json \
                     --worlds true,columns,boxes,amodal,partsamodal,parts3x,plainparts3x ;;
  standing) hybrids standing ;;  # round 24g: no slab, the grasped object's own columns stand
  standing-summary) $PY $U/hybrid.py summary $U/hybrid_standing.json --worlds true,columns,standing ;;
  boxparts)  # round 24h: each convex part a box, privileged (the whole top, its own underside) and deployable
    mkdir -p $U/rows/boxparts_table
    plains boxparts_table --columns boxparts
    hybrids boxpartsamodal
    wait ;;
  boxparts-summary)
    $PY $U/hybrid.py summary $U/hybrid_boxparts.json --worlds true,amodal,partsamodal,boxpartsamodal
    $PY $U/fine.py paired $U/boxparts.json "box parts, feet on the table=boxparts_table" \
        "parts, feet on the table=parts_table" "the plain twin (round 20: the arm and free neighbours)=arm_free_plain" ;;
  inertia-summary) $PY $U/hybrid.py summary $U/hybrid_inertia.json --worlds true,columns,twininertia,twincom,trueinertia ;;
  slope-summary) $PY $U/fine.py paired $U/slope.json "slope, feet on the table=slope_table" \
                     "slope, the mirror underside=slope_mirror" \
                     "the plain twin (round 20: the arm and free neighbours)=arm_free_plain" ;;
  fit-physics) fits arm_free_plain arm_free_target ;;
  score-physics) scores arm_free_plain arm_free_target ;;
  *) echo "unknown step $STEP; choose one of run fit score arm fit-arm score-arm convex fit-convex score-convex" \
          "physics fit-physics score-physics fine fine-summary hybrid hybrid-summary slope slope-summary sloped sloped-summary amodal amodal-summary slab slab-summary contacts contacts-summary parts parts-summary inertia inertia-summary truemesh truemesh-summary finer finer-summary standing standing-summary boxparts boxparts-summary" >&2
     exit 2 ;;
esac
