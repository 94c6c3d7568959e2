#!/usr/bin/env bash
# Trains models/default.safetensors: the auto-encoder, then the style
# transformer on its frozen latents, on Bandai Namco Research Motion Dataset
# 1 with the styles angry, old and musical held out (zero-shot evaluation).
# Settings, wall time and final losses are recorded in models/README.md.
#
#   models/train_default.sh [DATA_DIR]     (default ../shared/data/bandai-namco-1/data)
#   RECIPE=paper models/train_default.sh   the paper's recipe (eq. 12 on random
#                                          clip pairs): models/paper-recipe.safetensors
#
# The shipped model uses the content recipe (DESIGN.md "Beyond the paper"):
# style libraries that never hold the content's gesture, a supervised term
# toward the real performance of the content in the style (DTW-aligned),
# no identity/cyclic terms (they reward copying), a cosine learning rate.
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
if [ "${RECIPE:-content}" = paper ]; then
  # The first shipped model, now models/paper-recipe.safetensors: the
  # auto-encoder, then the paper's transformer recipe.
  time nice -n 10 "$TRAIN" autoencoder --data "$DATA" \
    --out "$WORK/autoencoder.safetensors" --holdout-styles "$HOLDOUT" \
    --steps 3000 --batch 32 --window 256 --lr 2e-3 --mirror --seed 1 \
    --threads 1 --log "$WORK/autoencoder.jsonl" --log-every 100 \
    --checkpoint "$WORK/autoencoder.ckpt"
  time nice -n 10 "$TRAIN" transformer --ae "$WORK/autoencoder.safetensors" \
    --data "$DATA" --out models/paper-recipe.safetensors \
    --holdout-styles "$HOLDOUT" --steps 4000 --batch 8 --lr 5e-4 --seed 1 \
    --threads 1 --log "$WORK/transformer.jsonl" --log-every 100 \
    --checkpoint "$WORK/transformer.ckpt"
else
  # The shipped model: the content recipe on the frozen auto-encoder of
  # models/paper-recipe.safetensors (the same auto-encoder, so the two
  # models differ only in the transformer's training). ~20 minutes here.
  time nice -n 10 "$TRAIN" transformer --ae models/paper-recipe.safetensors \
    --data "$DATA" --out models/default.safetensors --holdout-styles "$HOLDOUT" \
    --recipe content --supervised-weight 4 --no-identity --no-cyclic \
    --lr-schedule cosine --steps 24000 --batch 8 --lr 1e-3 --seed 1 \
    --threads 1 --log "$WORK/content.jsonl" --log-every 500 \
    --checkpoint "$WORK/content.ckpt" --checkpoint-every 1000
fi
