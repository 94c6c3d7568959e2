#!/usr/bin/env bash
# Trains models/default.safetensors: the auto-encoder, then the style
# transformer on its frozen latents, on Bandai Namco Research Motion Dataset
# 1 with the styles angry, old and musical held out (zero-shot evaluation).
# Settings, wall time and final losses are recorded in models/README.md.
#
#   models/train_default.sh [DATA_DIR]     (default ../shared/data/bandai-namco-1/data)
#
# Needs build/train/gestyle-train (configure with libtorch installed). Paths
# are relative to the repository root so that the provenance string in the
# model reads the same on every checkout. Intermediate files (auto-encoder,
# checkpoints, JSON-lines logs) go to build/models/; after an interruption,
# re-run the interrupted command with --resume.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

DATA="${1:-../shared/data/bandai-namco-1/data}"
TRAIN=build/train/gestyle-train
WORK=build/models
HOLDOUT=angry,old,musical
mkdir -p "$WORK"

# One libtorch thread: on this shared 2-core machine it ran 1.9x faster than
# two (13.5 vs 7.1 steps/s with another job running), with the same losses
# to 5 digits.
time nice -n 10 "$TRAIN" autoencoder --data "$DATA" \
  --out "$WORK/autoencoder.safetensors" --holdout-styles "$HOLDOUT" \
  --steps 3000 --batch 32 --window 256 --lr 2e-3 --mirror --seed 1 \
  --threads 1 --log "$WORK/autoencoder.jsonl" --log-every 100 \
  --checkpoint "$WORK/autoencoder.ckpt"

time nice -n 10 "$TRAIN" transformer --ae "$WORK/autoencoder.safetensors" \
  --data "$DATA" --out models/default.safetensors --holdout-styles "$HOLDOUT" \
  --steps 4000 --batch 8 --lr 5e-4 --seed 1 \
  --threads 1 --log "$WORK/transformer.jsonl" --log-every 100 \
  --checkpoint "$WORK/transformer.ckpt"
