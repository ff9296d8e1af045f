#!/usr/bin/env bash
# Retrains the shipped default model (model/weights/default.pt) from nothing, as docs/MODEL_CARD.md
# describes: ray-traced data, a first network on 48 scans, a second stage on 240 scans started from
# it (both with the paper's uniform 5 m layers and a constant learning rate, as they were run), a
# third stage on the same 240 scans with geometric layers and a cosine-decaying rate, the refinement
# head (mirror features) on 240 scans the network never saw. About 3.5 h on 2 CPU cores.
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
$VPR train --train "$DATA/train2" --val "$DATA/val" --refine "$DATA/refine" "$DATA/refine2" "$DATA/refine3" \
    -o "$RUNS/cpu_v6.pt" --init "$RUNS/cpu_v2.pt" --steps 7000 --refine-steps 36000 --refine-hidden 64 \
    --name vpr-cpu-v6 --layers geometric
.venv/bin/python scripts/select_default_rule.py "$RUNS/cpu_v6.pt"   # rule + threshold by validation F1, installs it
