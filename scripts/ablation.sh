#!/usr/bin/env bash
# Table 4 of the paper (§4.4): trains the style transformer once with every
# loss and once without each of L_identity, L_cyclic, L_structure and
# L_appearance, all on one frozen auto-encoder, evaluates each model with
# `gestyle eval` (soft swap, intra and inter pooled, held-out styles) and
# prints the table. Not part of CI: each model trains for minutes.
#
# usage: scripts/ablation.sh [--ae AE.safetensors] [--data DIR] [--out DIR]
#          [--steps N] [--ae-steps N] [--holdout-styles a,b,c]
#          [--definition reference|paper-text] [--seed S] [--join]
#          [--recipe paper|content]
# Without --ae an auto-encoder is trained first (OUT/ae.safetensors).
# --recipe content: the shipped model's recipe (models/train_default.sh)
# with and without each of its terms, judged against the real performance
# (leave-one-content-out libraries, soft swap at strengths 0.25, 0.5, 1).
# Needs build/train/gestyle-train (configure with Torch) and build/cli/gestyle.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA=../shared/data/bandai-namco-1/data
OUT=out/ablation
STEPS=2000
AE_STEPS=2000
HOLDOUT=angry,old,musical
DEFINITION=reference
SEED=1
AE=
JOIN=()
TRAIN=${GESTYLE_TRAIN:-build/train/gestyle-train}
GESTYLE=${GESTYLE:-build/cli/gestyle}

RECIPE=paper
usage() { sed -n '8,16p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --ae) AE=$2; shift 2 ;;
    --data) DATA=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --steps) STEPS=$2; shift 2 ;;
    --ae-steps) AE_STEPS=$2; shift 2 ;;
    --holdout-styles) HOLDOUT=$2; shift 2 ;;
    --definition) DEFINITION=$2; shift 2 ;;
    --seed) SEED=$2; shift 2 ;;
    --join) JOIN=(--join); shift ;;
    --recipe) RECIPE=$2; shift 2 ;;
    -h|--help) usage ;;
    *) echo "ablation.sh: unknown argument $1" >&2; usage ;;
  esac
done

for tool in "$TRAIN" "$GESTYLE"; do
  if [ ! -x "$tool" ]; then
    echo "ablation.sh: $tool not found; build it first" \
         "(cmake --build build --target gestyle-train gestyle)" >&2
    exit 1
  fi
done
if [ ! -d "$DATA" ]; then
  echo "ablation.sh: data directory $DATA not found (--data DIR)" >&2
  exit 1
fi
mkdir -p "$OUT"

if [ -z "$AE" ]; then
  AE=$OUT/ae.safetensors
  if [ ! -f "$AE" ]; then
    echo "=== auto-encoder ($AE_STEPS steps) -> $AE"
    "$TRAIN" autoencoder --data "$DATA" --out "$AE" --steps "$AE_STEPS" \
      --holdout-styles "$HOLDOUT" --seed "$SEED" --log "$OUT/ae.jsonl"
  fi
fi

if [ "$RECIPE" = content ]; then
  CONTENT=(--recipe content --lr-schedule cosine --lr 1e-3 --batch 8 --threads 1)
  # name:flags (the final recipe is "all")
  VARIANTS=("all:--supervised-weight 4 --no-identity --no-cyclic"
            "no-structure:--supervised-weight 4 --no-identity --no-cyclic --no-structure"
            "no-appearance:--supervised-weight 4 --no-identity --no-cyclic --no-appearance"
            "no-supervised:--supervised-weight 0 --no-identity --no-cyclic"
            "with-identity-cyclic:--supervised-weight 4")
elif [ "$RECIPE" = paper ]; then
  CONTENT=()
  # name:flag (no flag = every loss)
  VARIANTS=("no-identity:--no-identity" "no-cyclic:--no-cyclic"
            "no-structure:--no-structure" "no-appearance:--no-appearance"
            "all:")
else
  echo "ablation.sh: --recipe must be paper or content" >&2; exit 2
fi
for v in "${VARIANTS[@]}"; do
  name=${v%%:*}
  flag=${v#*:}
  model=$OUT/$name.safetensors
  if [ ! -f "$model" ]; then
    echo "=== transformer $name ($STEPS steps) -> $model"
    # shellcheck disable=SC2086  # $flag holds several options
    nice -n 10 "$TRAIN" transformer --ae "$AE" --data "$DATA" --out "$model" \
      --steps "$STEPS" --holdout-styles "$HOLDOUT" --seed "$SEED" \
      --log "$OUT/$name.jsonl" --quiet "${CONTENT[@]}" $flag
  fi
  echo "=== evaluate $name"
  if [ "$RECIPE" = content ]; then
    "$GESTYLE" eval --model "$model" --data "$DATA" --protocol inter \
      --style-library leave-one-content-out --strengths 0.25,0.5,1 \
      --methods soft --styles "$HOLDOUT" --definition "$DEFINITION" \
      --json "$OUT/$name.json" --markdown "$OUT/$name.md" --quiet >/dev/null
  else
    "$GESTYLE" eval --model "$model" --data "$DATA" --protocol both \
      --methods soft --styles "$HOLDOUT" --definition "$DEFINITION" \
      "${JOIN[@]}" --json "$OUT/$name.json" --markdown "$OUT/$name.md" \
      --quiet >/dev/null
  fi
done

# The first "| Soft swap" row at or after the line matching $1 in report $2,
# or a message naming it as the $3 row and status 1.
soft_swap_row() {
  local row
  row=$(awk -v from="$1" '$0 ~ from {p=1} p && /^\| Soft swap/{print; exit}' "$2")
  if [ -z "$row" ]; then
    echo "ablation.sh: no $3 row in $2" >&2
    return 1
  fi
  echo "$row"
}

TABLE=$OUT/table4.md
if [ "$RECIPE" = content ]; then
  # Table 4 against ground truth: the strength sweep row of each model.
  {
    echo "Table 4, content recipe (definition $DEFINITION; held-out styles" \
         "$HOLDOUT; inter, leave-one-content-out libraries; soft swap;" \
         "$STEPS steps each): reference error / style error vs real /" \
         "pairs nearer the library"
    echo
    echo "| Loss conditions | s=0.25 | s=0.5 | s=1 |"
    echo "|---|---|---|---|"
    for v in "${VARIANTS[@]}"; do
      name=${v%%:*}
      row=$(soft_swap_row '^Strength sweep' "$OUT/$name.md" "strength sweep") ||
        exit 1
      echo "$row" | awk -F' \\| ' -v label="$name" \
        '{ sub(/ \\|$/, "", $NF); printf "| %s", label; for (i = 2; i <= 4; ++i) printf " | %s", $i; print " |" }'
    done
  } >"$TABLE"
  cat "$TABLE"
  echo "(per-model reports: $OUT/*.md, $OUT/*.json)"
  exit 0
fi

# Table 4: the pooled soft-swap row of each model.
TABLE=$OUT/table4.md
{
  echo "Table 4 (definition $DEFINITION; held-out styles $HOLDOUT;" \
       "intra and inter pooled; soft swap)"
  echo
  echo "| Loss conditions | E_content mean | worst | w25% | E_style mean | worst | w25% | pairs | n content | n style |"
  echo "|---|---|---|---|---|---|---|---|---|---|"
  for v in "${VARIANTS[@]}"; do
    name=${v%%:*}
    label="w/o L_${name#no-}"
    [ "$name" = all ] && label="L (all losses)"
    # The pooled section's soft-swap row, without its label and windows.
    row=$(soft_swap_row '^## All protocols pooled' "$OUT/$name.md" \
          "pooled soft-swap") || exit 1
    echo "$row" | awk -F' \\| ' -v label="$label" \
      '{ printf "| %s", label; for (i = 2; i <= 10; ++i) printf " | %s", $i; print " |" }'
  done
} >"$TABLE"
cat "$TABLE"
echo "(per-model reports: $OUT/*.md, $OUT/*.json)"
