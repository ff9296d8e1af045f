#!/usr/bin/env bash
# Retrains the shipped default model (model/weights/default.pt) from nothing, as docs/MODEL_CARD.md
# describes: ray-traced data, a first network on 48 scans, a second stage on 240 scans started from
# it (both with the paper's uniform 5 m layers and a constant learning rate, as they were run), a
# third stage on the same 240 scans with geometric layers and a cosine-decaying rate, the refinement
# head (mirror features) on 240 scans the network never saw: vpr-cpu-v6, kept as model/weights/v6.pt.
# Then stage 4 on free-standing reflectors and stage 5 on sector base scenes, the snapshot with the
# best mean over the validation groups, and the head: vpr-cpu-v9. Then the neighbourhood vote on 168
# scans neither the network nor the head saw: vpr-cpu-v10. Then, on the same scans, the intensity
# vote for scans that carry intensity: vpr-cpu-v11. Then stage 8 on a wider field of view and its
# heads anew: vpr-cpu-v13. Then stage 9 with bare rooms, with and without reflectors, and its heads
# anew: vpr-cpu-v14, model/weights/v14.pt beside the default (the default before v26). Then stage
# 10: v13's network twice as wide, trained on stage 9's scans and high halls, and its heads anew:
# vpr-cpu-v26 (the default before v31). Then stage 11, an intensity head and its intensity vote on
# v26: vpr-cpu-v31 (the default before v37). Then stage 12, a range floor for v31's heads, no
# weight changed: vpr-cpu-v37 (the default before v43). Then stage 13, the region gate, no weight
# changed: vpr-cpu-v43 (the default before v44). Then stage 14, the gate's test made on a core 0.2
# above the threshold, no weight changed: vpr-cpu-v44, the default. About 10 h on 2 CPU cores.
# Resumable: run it again after an interruption and each stage continues from its checkpoint.
set -euo pipefail
cd "$(dirname "$0")/.."
VPR=.venv/bin/vpr
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
mkdir -p "$RUNS"
kinds=street,office,plaza,plant_room,symmetric,no_reflector
$VPR synth -o "$DATA/train" --kinds $kinds --count 8 --seed 0      # seeds 0-7: stage 1
$VPR synth -o "$DATA/train2" --kinds $kinds --count 40 --seed 0    # seeds 0-39: stage 2
$VPR synth -o "$DATA/refine" --kinds $kinds --count 8 --seed 40    # seeds 40-47: refinement head
$VPR synth -o "$DATA/refine2" --kinds $kinds --count 16 --seed 48  # seeds 48-63: more for v3's head
$VPR synth -o "$DATA/refine3" --kinds $kinds --count 16 --seed 64  # seeds 64-79: more for v6's head
$VPR synth -o "$DATA/val" --kinds $kinds --count 2 --seed 500      # validation
$VPR synth -o "$DATA/test" --kinds $kinds --count 4 --seed 1000    # held-out test (docs/RESULTS.md)
[ -f "$RUNS/cpu_v1.pt" ] || $VPR train --train "$DATA/train" --val "$DATA/val" -o "$RUNS/cpu_v1.pt" \
    --steps 3000 --refine-steps 1500 --name vpr-cpu --layers uniform --lr-schedule constant
[ -f "$RUNS/cpu_v2.pt" ] || $VPR train --train "$DATA/train2" --val "$DATA/val" --refine "$DATA/refine" \
    -o "$RUNS/cpu_v2.pt" --init "$RUNS/cpu_v1.pt" --steps 3000 --refine-steps 3000 --name vpr-cpu-v2 \
    --layers uniform --lr-schedule constant
# Stage 3 and the head (version 2 mirror features, 64 wide, 36,000 steps, 240 head scans): vpr-cpu-v6.
# The shipped file got its head in a later run on stage 3's network (scripts/retrain_head.py); same recipe.
[ -f "$RUNS/cpu_v6.pt" ] || $VPR train --train "$DATA/train2" --val "$DATA/val" --refine "$DATA/refine" "$DATA/refine2" "$DATA/refine3" \
    -o "$RUNS/cpu_v6.pt" --init "$RUNS/cpu_v2.pt" --steps 7000 --refine-steps 36000 --refine-hidden 64 \
    --name vpr-cpu-v6 --layers geometric
if [ ! -f "$RUNS/net_v8.pt" ]; then   # v6 installed (rule + threshold by validation F1): stage 4 starts from it
    .venv/bin/python scripts/select_default_rule.py "$RUNS/cpu_v6.pt"
    cp model/weights/default.pt model/weights/v6.pt
fi
# Stage 4: free-standing reflectors (vpr-cpu-v8's network: the best pooled validation step, 600, kept).
$VPR synth -o "$DATA/rr_train" --kinds random_reflectors --count 80 --seed 0
$VPR synth -o "$DATA/rr_val" --kinds random_reflectors --count 4 --seed 500
$VPR synth -o "$DATA/rr_refine" --kinds random_reflectors --count 40 --seed 100
[ -f "$RUNS/net_v8.pt" ] || $VPR finetune --model model/weights/default.pt --train "$DATA/train2" "$DATA/rr_train" \
    --val "$DATA/val" "$DATA/rr_val" --refine "$DATA/val" --refine-steps 200 --refine-hidden 64 \
    -o "$RUNS/net_v8.pt" --steps 4000 --lr 2e-4 --name vpr-cpu-v8
# Stage 5: geometry no layout has (reflector-free synthetic scans cut to a sector, as point-cloud base
# scenes with random reflectors), snapshots every 500 steps, the best mean over the validation groups
# kept (the shipped run kept snapshots from step 2,000 on only), then the head: vpr-cpu-v9.
PYTHONPATH=. .venv/bin/python -m bench.partial_bases -o "$DATA/partial_bases" --seeds 600-605
PYTHONPATH=. .venv/bin/python -m bench.partial_bases -o "$DATA/partial_bases_train" --seeds 700-739
for f in "$DATA"/partial_bases/*.ply; do $VPR synth -o "$DATA/base_val/$(basename "$f" .ply)" --base "$f" --count 2 --seed 5000; done
for f in "$DATA"/partial_bases_train/*.ply; do $VPR synth -o "$DATA/base_train/$(basename "$f" .ply)" --base "$f" --count 2 --seed 6000; done
[ -f "$RUNS/net_v9.pt" ] || $VPR finetune --model "$RUNS/net_v8.pt" --train "$DATA/train2" "$DATA/rr_train" "$DATA"/base_train/* \
    --val "$DATA/val" "$DATA/rr_val" "$DATA"/base_val/* --refine "$DATA/val" --refine-steps 200 --refine-hidden 64 \
    -o "$RUNS/net_v9.pt" --steps 4000 --lr 2e-4 --name vpr-cpu-v9 --snapshot-every 500
[ -f "$RUNS/net_v9_kept.pt" ] || PYTHONPATH=. .venv/bin/python scripts/select_snapshot.py "$RUNS/net_v9.pt" \
    -o "$RUNS/net_v9_kept.pt" --min-step 2000
[ -f "$RUNS/cpu_v9.pt" ] || PYTHONPATH=. .venv/bin/python scripts/retrain_head.py "$RUNS/net_v9_kept.pt" -o "$RUNS/cpu_v9.pt" \
    --name vpr-cpu-v9 --refine "$DATA/refine" "$DATA/refine2" "$DATA/refine3" "$DATA/rr_refine" \
    --val "$DATA/val" "$DATA/rr_val" --steps 36000 --hidden 64
# Stage 6: the neighbourhood vote (model/vote.py) on v9's scores of scans no earlier stage used: vpr-cpu-v10.
$VPR synth -o "$DATA/stack" --kinds $kinds --count 16 --seed 200                # seeds 200-215
$VPR synth -o "$DATA/rr_stack" --kinds random_reflectors --count 32 --seed 200  # seeds 200-231
PYTHONPATH=. .venv/bin/python -m bench.partial_bases -o "$DATA/partial_bases_stack" --seeds 900-919
for f in "$DATA"/partial_bases_stack/*.ply; do $VPR synth -o "$DATA/base_stack/$(basename "$f" .ply)" --base "$f" --count 2 --seed 8000; done
[ -f "$RUNS/cpu_v10.pt" ] || PYTHONPATH=. .venv/bin/python scripts/train_vote.py "$RUNS/cpu_v9.pt" -o "$RUNS/cpu_v10.pt" \
    --name vpr-cpu-v10 --scans "$DATA/stack" "$DATA/rr_stack" "$DATA"/base_stack/* --val "$DATA/val" "$DATA/rr_val"
PYTHONPATH=. .venv/bin/python scripts/select_default_rule.py "$RUNS/cpu_v10.pt" --val "$DATA/val" "$DATA/rr_val"   # installs it
# Stage 7: the intensity vote (model/vote.py, IntensityTables) on the same scans' intensity, its
# output shifted to v10's threshold on the validation scans: vpr-cpu-v11, installed as the default.
[ -f "$RUNS/cpu_v11.pt" ] || PYTHONPATH=. .venv/bin/python scripts/train_vote.py model/weights/default.pt -o "$RUNS/cpu_v11.pt" \
    --intensity --name vpr-cpu-v11 --scans "$DATA/stack" "$DATA/rr_stack" "$DATA"/base_stack/* --val "$DATA/val" "$DATA/rr_val"
cp "$RUNS/cpu_v11.pt" model/weights/default.pt
# The heads anew on a fine-tuned network (stages 8 and 9): the refinement head, the geometry vote,
# the rule and threshold (installed), then the intensity vote, installed as the default.
# heads_anew VERSION NETWORK "HEAD SCANS" "VALIDATION SCANS" "VOTE SCANS"
heads_anew() {
    local version=$1 network=$2 refine=$3 val=$4 stack=$5 head_options=${6:-}
    [ -f "$RUNS/cpu_${version}_head.pt" ] || PYTHONPATH=. .venv/bin/python scripts/retrain_head.py "$network" \
        -o "$RUNS/cpu_${version}_head.pt" --name "vpr-cpu-$version" --refine $refine --val $val --steps 36000 --hidden 64 \
        $head_options
    [ -f "$RUNS/cpu_${version}_vote.pt" ] || PYTHONPATH=. .venv/bin/python scripts/train_vote.py "$RUNS/cpu_${version}_head.pt" \
        -o "$RUNS/cpu_${version}_vote.pt" --name "vpr-cpu-$version" --scans $stack --val $val
    PYTHONPATH=. .venv/bin/python scripts/select_default_rule.py "$RUNS/cpu_${version}_vote.pt" --val $val   # installs it
    [ -f "$RUNS/cpu_${version}.pt" ] || PYTHONPATH=. .venv/bin/python scripts/train_vote.py model/weights/default.pt \
        -o "$RUNS/cpu_${version}.pt" --intensity --name "vpr-cpu-$version" --scans $stack --val $val
    cp "$RUNS/cpu_${version}.pt" model/weights/default.pt
}
# Stage 8: a wider vertical field of view (vpr synth --wide-elevation: lowest -72..-40, highest
# +60..+90 degrees) beside earlier -40..+60 scans; the snapshot with the best mean over five
# validation groups, the elevations judged recorded, then head, vote, rule and intensity vote
# anew on that network: vpr-cpu-v13, installed as the default.
$VPR synth -o "$DATA/train_wide" --kinds $kinds --count 14 --seed 300 --wide-elevation
$VPR synth -o "$DATA/rr_train_wide" --kinds random_reflectors --count 24 --seed 300 --wide-elevation
$VPR synth -o "$DATA/train_replay" --kinds $kinds --count 8 --seed 0
$VPR synth -o "$DATA/rr_train_replay" --kinds random_reflectors --count 16 --seed 0
$VPR synth -o "$DATA/val_wide" --kinds $kinds --count 2 --seed 510 --wide-elevation
$VPR synth -o "$DATA/rr_val_wide" --kinds random_reflectors --count 4 --seed 510 --wide-elevation
PYTHONPATH=. .venv/bin/python -m bench.partial_bases -o "$DATA/partial_bases_wide" --seeds 740-751
for f in "$DATA"/partial_bases_wide/*.ply; do $VPR synth -o "$DATA/base_train_wide/$(basename "$f" .ply)" --base "$f" --count 2 --seed 6500 --wide-elevation; done
$VPR synth -o "$DATA/refine_wide" --kinds $kinds --count 8 --seed 330 --wide-elevation
$VPR synth -o "$DATA/rr_refine_wide" --kinds random_reflectors --count 16 --seed 330 --wide-elevation
$VPR synth -o "$DATA/stack_wide" --kinds $kinds --count 4 --seed 230 --wide-elevation
$VPR synth -o "$DATA/rr_stack_wide" --kinds random_reflectors --count 8 --seed 230 --wide-elevation
VAL8="$DATA/val $DATA/rr_val $DATA/val_wide $DATA/rr_val_wide"
STACK8="$DATA/stack $DATA/rr_stack $DATA/base_stack/* $DATA/stack_wide $DATA/rr_stack_wide"
[ -f "$RUNS/net_v13.pt" ] || $VPR finetune --model "$RUNS/cpu_v11.pt" --train "$DATA/train_wide" "$DATA/rr_train_wide" \
    "$DATA"/base_train_wide/* "$DATA/train_replay" "$DATA/rr_train_replay" --val $VAL8 --refine "$DATA/val" \
    --refine-steps 200 --refine-hidden 64 -o "$RUNS/net_v13.pt" --steps 2000 --lr 2e-4 --name vpr-cpu-v13 --snapshot-every 500
[ -f "$RUNS/net_v13_kept.pt" ] || PYTHONPATH=. .venv/bin/python scripts/select_snapshot.py "$RUNS/net_v13.pt" \
    -o "$RUNS/net_v13_kept.pt" --group "val=$DATA/val" --group "rr_val=$DATA/rr_val" --group "base_val=$DATA/base_val/*" \
    --group "val_wide=$DATA/val_wide" --group "rr_val_wide=$DATA/rr_val_wide"
PYTHONPATH=. .venv/bin/python scripts/record_elevation_band.py "$RUNS/net_v13_kept.pt" --scans "$DATA/train_wide" \
    "$DATA/rr_train_wide" "$DATA"/base_train_wide/* "$DATA/train_replay" "$DATA/rr_train_replay"
REFINE8="$DATA/refine $DATA/refine2 $DATA/refine3 $DATA/rr_refine $DATA/refine_wide $DATA/rr_refine_wide"
heads_anew v13 "$RUNS/net_v13_kept.pt" "$REFINE8" "$VAL8" "$STACK8"
# Stage 9: rooms. Bare rooms, corridors and halls (`bare_room`) and the same with free-standing
# reflectors (`bare_room_reflectors`), at a wide and at the -40..+60 field of view, beside stage 8's
# scans; among the snapshots that keep two bare-room sets clean, the network with the best mean
# over six validation groups (stage 8's five + rooms_val, the run's own best step among the
# candidates), then head, vote, rule and intensity vote anew: vpr-cpu-v14.
rooms=bare_room,bare_room_reflectors
$VPR synth -o "$DATA/rooms_train" --kinds $rooms --count 32 --seed 400 --wide-elevation
$VPR synth -o "$DATA/rooms_train_narrow" --kinds $rooms --count 16 --seed 450
$VPR synth -o "$DATA/rooms_val" --kinds $rooms --count 3 --seed 520 --wide-elevation
$VPR synth -o "$DATA/rooms_refine" --kinds $rooms --count 8 --seed 330 --wide-elevation
$VPR synth -o "$DATA/rooms_refine_narrow" --kinds $rooms --count 4 --seed 340
$VPR synth -o "$DATA/rooms_stack" --kinds $rooms --count 4 --seed 230 --wide-elevation
$VPR synth -o "$DATA/rooms_stack_narrow" --kinds $rooms --count 2 --seed 240
VAL9="$VAL8 $DATA/rooms_val"
STACK9="$STACK8 $DATA/rooms_stack $DATA/rooms_stack_narrow"
[ -f "$RUNS/net_v14.pt" ] || $VPR finetune --model "$RUNS/cpu_v13.pt" --train "$DATA/train_wide" "$DATA/rr_train_wide" \
    "$DATA"/base_train_wide/* "$DATA/train_replay" "$DATA/rr_train_replay" "$DATA/rooms_train" "$DATA/rooms_train_narrow" \
    --val $VAL9 --refine "$DATA/val" --refine-steps 200 --refine-hidden 64 -o "$RUNS/net_v14.pt" --steps 1200 --lr 2e-4 \
    --name vpr-cpu-v14 --snapshot-every 100
# Only a snapshot whose network alone removes at most 0.05 % of two bare-room sets no stage uses
# may be kept (docs/RESULTS.md, "The constrained choice measured": one run's snapshots differ by
# three orders of magnitude there, and F1 cannot see it). v14's step 400 was chosen without this
# limit among steps 300-1200 every 300; rerun with it, the choice keeps step 400 again.
$VPR synth -o "$DATA/bare_val" --kinds bare_room --count 6 --seed 530 --wide-elevation
$VPR synth -o "$DATA/bare_val_narrow" --kinds bare_room --count 6 --seed 540
[ -f "$RUNS/net_v14_kept.pt" ] || PYTHONPATH=. .venv/bin/python scripts/select_snapshot.py "$RUNS/net_v14.pt" --with-run-best \
    -o "$RUNS/net_v14_kept.pt" --group "val=$DATA/val" --group "rr_val=$DATA/rr_val" --group "base_val=$DATA/base_val/*" \
    --group "val_wide=$DATA/val_wide" --group "rr_val_wide=$DATA/rr_val_wide" --group "rooms_val=$DATA/rooms_val" \
    --reflector-free "bare_val=$DATA/bare_val" --reflector-free "bare_val_narrow=$DATA/bare_val_narrow" --max-removed 0.05
heads_anew v14 "$RUNS/net_v14_kept.pt" "$REFINE8 $DATA/rooms_refine $DATA/rooms_refine_narrow" "$VAL9" "$STACK9"
# Stage 10: v13's network made twice as wide (model/widen.py: every channel copied, so it starts as
# v13's function), trained on stage 9's scans and bare halls scanned from high up, with and without
# free-standing reflectors; among the snapshots within 0.2 % on six reflector-free limit sets, the
# best mean over stage 9's six groups (step 500); then heads anew, the head with evidence dropout
# and the version-3 mirror columns, the votes with more reflector-free scans: vpr-cpu-v26, the
# default (docs/RESULTS.md, "A wider network"); v14 beside it as model/weights/v14.pt.
halls=bare_hall_high
both_hall_kinds() {   # NAME COUNT SEED [synth options]: high_NAME reflector-free, hr_NAME with reflectors, same seeds
    local name=$1 count=$2 seed=$3; shift 3
    $VPR synth -o "$DATA/high_$name" --kinds $halls --count "$count" --seed "$seed" "$@"
    $VPR synth -o "$DATA/hr_$name" --kinds bare_hall_high_reflectors --count "$count" --seed "$seed" "$@"
}
both_hall_kinds train 24 700 --wide-elevation
both_hall_kinds train_narrow 12 740
both_hall_kinds refine 4 780 --wide-elevation
both_hall_kinds refine_narrow 2 790
both_hall_kinds stack 2 800 --wide-elevation
both_hall_kinds stack_narrow 1 810
$VPR synth -o "$DATA/high_val" --kinds $halls --count 6 --seed 550 --wide-elevation
$VPR synth -o "$DATA/high_val_narrow" --kinds $halls --count 6 --seed 560
$VPR synth -o "$DATA/high_val2" --kinds $halls --count 6 --seed 570 --wide-elevation
$VPR synth -o "$DATA/high_val2_narrow" --kinds $halls --count 6 --seed 580
PYTHONPATH=. .venv/bin/python -m bench.partial_bases -o "$DATA/partial_bases_refine" --seeds 920-939
for f in "$DATA"/partial_bases_refine/*.ply; do $VPR synth -o "$DATA/base_refine/$(basename "$f" .ply)" --base "$f" --count 2 --seed 8500; done
$VPR synth -o "$DATA/bare_stack" --kinds bare_room --count 8 --seed 260 --wide-elevation
$VPR synth -o "$DATA/bare_stack_narrow" --kinds bare_room --count 4 --seed 270
$VPR synth -o "$DATA/high_stack2" --kinds $halls --count 4 --seed 820 --wide-elevation
[ -f "$RUNS/v13_x2.pt" ] || PYTHONPATH=. .venv/bin/python scripts/widen_model.py "$RUNS/cpu_v13.pt" -o "$RUNS/v13_x2.pt" \
    --factor 2 --noise 0.01 --name vpr-cpu-x2-v13
[ -f "$RUNS/net_v26.pt" ] || $VPR finetune --model "$RUNS/v13_x2.pt" --train "$DATA/train_wide" "$DATA/rr_train_wide" \
    "$DATA"/base_train_wide/* "$DATA/train_replay" "$DATA/rr_train_replay" "$DATA/rooms_train" "$DATA/rooms_train_narrow" \
    "$DATA/high_train" "$DATA/high_train_narrow" "$DATA/hr_train" "$DATA/hr_train_narrow" \
    --val $VAL9 --refine "$DATA/val" --refine-steps 200 --refine-hidden 64 -o "$RUNS/net_v26.pt" --steps 1200 --stop-after 600 \
    --lr 2e-4 --name vpr-cpu-v26 --snapshot-every 100
[ -f "$RUNS/net_v26_kept.pt" ] || PYTHONPATH=. .venv/bin/python scripts/select_snapshot.py "$RUNS/net_v26.pt" \
    -o "$RUNS/net_v26_kept.pt" --group "val=$DATA/val" --group "rr_val=$DATA/rr_val" --group "base_val=$DATA/base_val/*" \
    --group "val_wide=$DATA/val_wide" --group "rr_val_wide=$DATA/rr_val_wide" --group "rooms_val=$DATA/rooms_val" \
    --reflector-free "bare_val=$DATA/bare_val" --reflector-free "bare_val_narrow=$DATA/bare_val_narrow" \
    --reflector-free "high_val=$DATA/high_val" --reflector-free "high_val_narrow=$DATA/high_val_narrow" \
    --reflector-free "high_val2=$DATA/high_val2" --reflector-free "high_val2_narrow=$DATA/high_val2_narrow" --max-removed 0.2
REFINE10="$REFINE8 $DATA/rooms_refine $DATA/rooms_refine_narrow $DATA/high_refine $DATA/high_refine_narrow $DATA/hr_refine \
$DATA/hr_refine_narrow $DATA/base_refine/*"
STACK10="$STACK9 $DATA/high_stack $DATA/high_stack_narrow $DATA/hr_stack $DATA/hr_stack_narrow $DATA/bare_stack \
$DATA/bare_stack_narrow $DATA/high_stack2"
heads_anew v26 "$RUNS/net_v26_kept.pt" "$REFINE10" "$VAL9" "$STACK10" "--evidence-dropout 0.5 --mirror-version 3"
cp "$RUNS/cpu_v14.pt" model/weights/v14.pt   # heads_anew installed each model in turn; v26's is the last
# Stage 11: an intensity head on v26's network (v26's 420 head scans; evidence dropout 0.5 and
# intensity dropout 0.25) and the intensity vote anew on it, with 24 more reflector-free vote scans:
# vpr-cpu-v31, the default (docs/RESULTS.md, "Intensity dropout for the intensity head", and
# "vpr-cpu-v31 becomes the default").
$VPR synth -o "$DATA/bare_stack3" --kinds bare_room --count 8 --seed 280 --wide-elevation
$VPR synth -o "$DATA/bare_stack3_narrow" --kinds bare_room --count 4 --seed 290
$VPR synth -o "$DATA/free_stack" --kinds symmetric,no_reflector --count 4 --seed 600
$VPR synth -o "$DATA/free_stack_wide" --kinds symmetric,no_reflector --count 4 --seed 610 --wide-elevation
[ -f "$RUNS/cpu_v31_head.pt" ] || PYTHONPATH=. .venv/bin/python scripts/retrain_head.py "$RUNS/cpu_v26.pt" \
    -o "$RUNS/cpu_v31_head.pt" --name vpr-cpu-v31 --refine $REFINE10 --val $VAL9 --steps 36000 --hidden 64 \
    --evidence-dropout 0.5 --intensity-dropout 0.25 --mirror-version 3 --intensity
[ -f "$RUNS/cpu_v31.pt" ] || PYTHONPATH=. .venv/bin/python scripts/train_vote.py "$RUNS/cpu_v31_head.pt" \
    -o "$RUNS/cpu_v31.pt" --intensity --name vpr-cpu-v31 --val $VAL9 --scans $STACK10 "$DATA/bare_stack3" \
    "$DATA/bare_stack3_narrow" "$DATA/free_stack" "$DATA/free_stack_wide"
# Its threshold stays v26's 0.35, the one the validation limit rule chooses (prints the table):
PYTHONPATH=. .venv/bin/python scripts/select_threshold.py "$RUNS/cpu_v31.pt" --val $VAL9 --reflector-free \
    "$DATA/bare_val" "$DATA/bare_val_narrow" "$DATA/high_val" "$DATA/high_val_narrow" "$DATA/high_val2" "$DATA/high_val2_narrow"
# Stage 12: v31's heads read the range with a floor of 2 m (docs/RESULTS.md, "A range floor for
# the heads"): vpr-cpu-v37, the default; the threshold rule keeps 0.35 (prints the table).
PYTHONPATH=. .venv/bin/python scripts/set_head_min_range.py "$RUNS/cpu_v31.pt" -o "$RUNS/cpu_v37.pt" \
    --min-range 2.0 --name vpr-cpu-v37
PYTHONPATH=. .venv/bin/python scripts/select_threshold.py "$RUNS/cpu_v37.pt" --val $VAL9 --reflector-free \
    "$DATA/bare_val" "$DATA/bare_val_narrow" "$DATA/high_val" "$DATA/high_val_narrow" "$DATA/high_val2" "$DATA/high_val2_narrow"
# Stage 13: a point goes only as part of a ghost region (docs/RESULTS.md, "The region gate"):
# bench.region_gate chooses the gate and its threshold on the same sets (prints the table: 30
# square degrees, anywhere in the scan, at 0.35); vpr-cpu-v43 (the default before v44).
.venv/bin/python -m bench.region_gate "$RUNS/cpu_v37.pt" --val $VAL9 --limit "$DATA/bare_val" "$DATA/bare_val_narrow" \
    "$DATA/high_val" "$DATA/high_val_narrow" "$DATA/high_val2" "$DATA/high_val2_narrow" --cache "$RUNS/region_gate_scores"
PYTHONPATH=. .venv/bin/python scripts/set_region_gate.py "$RUNS/cpu_v37.pt" -o "$RUNS/cpu_v43.pt" \
    --min-size 30 --unit deg2 --name vpr-cpu-v43
cp "$RUNS/cpu_v43.pt" model/weights/default.pt
# Stage 14: the gate's size test made on the points 0.2 above the threshold, a region at the
# threshold going with the core it holds (docs/RESULTS.md, "A core for the region gate"):
# bench.region_growth chooses core level and drop on the same sets (prints the table: core 0.55,
# drop 0.20, so threshold 0.35 with a core margin of 0.2); vpr-cpu-v44, the default.
.venv/bin/python -m bench.region_growth "$RUNS/cpu_v43.pt" --val $VAL9 --limit "$DATA/bare_val" "$DATA/bare_val_narrow" \
    "$DATA/high_val" "$DATA/high_val_narrow" "$DATA/high_val2" "$DATA/high_val2_narrow" --cache "$RUNS/region_gate_scores"
PYTHONPATH=. .venv/bin/python scripts/set_region_gate.py "$RUNS/cpu_v43.pt" -o "$RUNS/cpu_v44.pt" \
    --min-size 30 --unit deg2 --core-margin 0.2 --name vpr-cpu-v44
cp "$RUNS/cpu_v44.pt" model/weights/default.pt
