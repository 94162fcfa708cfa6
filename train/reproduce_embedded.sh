#!/usr/bin/env bash
# Reproduce the shipped VCICN (splatsearch/models/vcicn_embedded) from scratch on this CPU:
#   bash train/reproduce_embedded.sh [OUT]        (default OUT: runs/vcicn_embedded; about 1.5 h on 2 cores)
# Every step resumes: a rerun after an interruption continues where it stopped.
# 1. harvest train homes 0:106 and held-out homes 106:116 with the bench's robot (160x120) and the full
#    agent's hybrid NVSM views at 128 px; check both; export the held-out set to Hugging Face and verify it;
# 2. fine-tune with configs/train/embedded.yaml (OUT/vcicn/best is the lowest validation loss: the shipped one);
# 3. evaluate it on the held-out homes against Telea, Navier-Stokes and no inpainting.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/vcicn_embedded}
S=(--set sim.camera.width=160 --set sim.camera.height=120 --set agent.nvsm_views=hybrid --set agent.nvsm.image_size=128)
splatsearch datagen harvest --split train --scenes 0:106 --num-workers 2 --out "$OUT/data/train" "${S[@]}"
splatsearch datagen harvest --split train --scenes 106:116 --num-workers 2 --out "$OUT/data/heldout" "${S[@]}"
splatsearch datagen check "$OUT/data/train"
splatsearch datagen check "$OUT/data/heldout"
splatsearch datagen export --in "$OUT/data/heldout" --out "$OUT/data/heldout_hf" --format hf --verify
accelerate launch --quiet --cpu --num_processes 1 --num_machines 1 --mixed_precision no --dynamo_backend no \
  --num_cpu_threads_per_process 2 train/finetune.py --config embedded \
  --train_data "$OUT/data/train/shard-*.tar" --validation_data "$OUT/data/heldout/shard-*.tar" \
  --output_dir "$OUT/vcicn" --report_to none --resume_from_checkpoint latest
splatsearch eval inpaint --checkpoint "$OUT/vcicn/best" --data "$OUT/data/heldout" --out "$OUT/eval" \
  --methods vcicn,telea,ns,none
echo "the checkpoint: $OUT/vcicn/best (compare with splatsearch/models/vcicn_embedded and its MODEL_CARD.md)"
