#!/usr/bin/env bash
# Trains the shipped models. Settings, wall times and final losses are in
# models/README.md; each model file's provenance records its exact command.
#
#   models/train_default.sh [--out FILE]
#                           [--recipe style|realtime|content|paper]
#                           [--data-root DIR]
#
#   --recipe style    (default) models/default.safetensors: the style recipe
#                     (issue 28) on dataset 1 and the dataset-2 locomotion
#                     subset, with the style code's neutral speeds
#   --recipe realtime models/realtime.safetensors (issue 32): the style
#                     recipe on a causal auto-encoder (gestyle-train
#                     autoencoder --geometry causal, on dataset 1 as the
#                     default model's), 4 model frames of latency
#   --recipe content  models/content-recipe.safetensors: the previous round's
#                     content recipe on dataset 1
#   --recipe paper    models/paper-recipe.safetensors: the paper's recipe
#                     (the auto-encoder, then eq. 12 on random clip pairs)
#   --out FILE        where the model goes (default build/models/<recipe>.
#                     safetensors: the shipped files are never overwritten
#                     unless named here)
#   --data-root DIR   the shared data (default ../shared/data)
#
# Held out of every training: the styles angry, old, musical (dataset 1) and
# elderly (dataset 2), and the contents guide (dataset 1) and walk (dataset
# 2), so that gestyle eval can judge unseen styles and unseen gestures.
#
# Needs build/train/gestyle-train (configure with libtorch installed). Paths
# are relative to the repository root so that the provenance string in the
# model reads the same on every checkout. Checkpoints and JSON-lines logs go
# to build/models/; after an interruption, re-run with the same options:
# the transformer stages pass --resume when their checkpoint exists.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

RECIPE=style
OUT=
DATA_ROOT=../shared/data
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --recipe) RECIPE="$2"; shift 2 ;;
    --data-root) DATA_ROOT="$2"; shift 2 ;;
    *) echo "train_default.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
D1="$DATA_ROOT/bandai-namco-1/data"
D2="$DATA_ROOT/bandai-namco-2-locomotion/data"
TRAIN=build/train/gestyle-train
WORK=build/models
OUT=${OUT:-$WORK/$RECIPE.safetensors}
mkdir -p "$WORK"
resume() { [ -f "$1" ] && echo --resume || true; }

# One libtorch thread: on this shared 2-core machine it ran 1.9x faster than
# two (13.5 vs 7.1 steps/s with another job running), with the same losses
# to 5 digits.
case "$RECIPE" in
  paper)
    time nice -n 10 "$TRAIN" autoencoder --data "$D1" \
      --out "$WORK/autoencoder.safetensors" --holdout-styles angry,old,musical \
      --steps 3000 --batch 32 --window 256 --lr 2e-3 --mirror --seed 1 \
      --threads 1 --log "$WORK/autoencoder.jsonl" --log-every 100 \
      --checkpoint "$WORK/autoencoder.ckpt"
    time nice -n 10 "$TRAIN" transformer --ae "$WORK/autoencoder.safetensors" \
      --data "$D1" --out "$OUT" --holdout-styles angry,old,musical \
      --steps 4000 --batch 8 --lr 5e-4 --seed 1 --threads 1 \
      --log "$WORK/transformer.jsonl" --log-every 100 \
      --checkpoint "$WORK/transformer.ckpt" $(resume "$WORK/transformer.ckpt")
    ;;
  content)
    # On the frozen auto-encoder of models/paper-recipe.safetensors.
    time nice -n 10 "$TRAIN" transformer --ae models/paper-recipe.safetensors \
      --data "$D1" --out "$OUT" --holdout-styles angry,old,musical \
      --recipe content --supervised-weight 4 --no-identity --no-cyclic \
      --lr-schedule cosine --steps 24000 --batch 8 --lr 1e-3 --seed 1 \
      --threads 1 --log "$WORK/content.jsonl" --log-every 500 \
      --checkpoint "$WORK/content.ckpt" --checkpoint-every 1000 \
      $(resume "$WORK/content.ckpt")
    ;;
  style)
    # On the same frozen auto-encoder (trained on dataset 1 only, so it never
    # saw dataset 2's elderly either: --ae-unseen-styles). About 37 minutes.
    time nice -n 10 "$TRAIN" transformer --ae models/paper-recipe.safetensors \
      --data "$D1,$D2" --out "$OUT" \
      --holdout-styles angry,old,musical,elderly --ae-unseen-styles elderly \
      --holdout-contents guide,dataset-2:walk --recipe style --lookahead 0 \
      --lr-schedule cosine --steps 50000 --batch 8 --lr 1e-3 --seed 1 \
      --threads 1 --log "$WORK/style.jsonl" --log-every 1000 \
      --checkpoint "$WORK/style.ckpt" --checkpoint-every 1000 \
      $(resume "$WORK/style.ckpt")
    ;;
  realtime)
    # The causal auto-encoder, as the paper recipe's but with --geometry
    # causal and twice the steps (it cannot look ahead, and its loss was
    # still falling at 3000), then the style recipe on it, as for style.
    time nice -n 10 "$TRAIN" autoencoder --data "$D1" --geometry causal \
      --out "$WORK/realtime-autoencoder.safetensors" \
      --holdout-styles angry,old,musical --steps 6000 --batch 32 --window 256 \
      --lr 2e-3 --mirror --seed 1 --threads 1 \
      --log "$WORK/realtime-autoencoder.jsonl" --log-every 100 \
      --checkpoint "$WORK/realtime-autoencoder.ckpt" \
      $(resume "$WORK/realtime-autoencoder.ckpt")
    time nice -n 10 "$TRAIN" transformer \
      --ae "$WORK/realtime-autoencoder.safetensors" \
      --data "$D1,$D2" --out "$OUT" \
      --holdout-styles angry,old,musical,elderly --ae-unseen-styles elderly \
      --holdout-contents guide,dataset-2:walk --recipe style --lookahead 0 \
      --lr-schedule cosine --steps ${REALTIME_STEPS:-50000} --batch 8 --lr 1e-3 \
      --seed 1 --threads 1 --log "$WORK/realtime.jsonl" --log-every 1000 \
      --checkpoint "$WORK/realtime.ckpt" --checkpoint-every 1000 \
      $(resume "$WORK/realtime.ckpt")
    ;;
  *) echo "train_default.sh: --recipe is style, realtime, content or paper" >&2; exit 2 ;;
esac
echo "train_default.sh: wrote $OUT"
