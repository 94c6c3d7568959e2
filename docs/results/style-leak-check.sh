#!/bin/sh
# Inter pairs on the held-out styles: the hand-trajectory error (reference
# definition, --trim 0) of each result against its content clip and against
# its style clip. Prints one TSV row per pair and method, then the means.
# usage: docs/results/style-leak-check.sh [MODEL] [DATA]   (from the repo root)
set -eu
MODEL=${1:-models/default.safetensors}
DATA=${2:-../shared/data/bandai-namco-1/data}
G=build/cli/gestyle
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
mean() { python3 -c 'import json,sys; print(json.load(sys.stdin)["content"]["mean"])'; }
printf 'content\tstyle_clip\tmethod\tvs_content\tvs_style_clip\n'
for c in bow bye byebye guide respond; do
  for s in bow bye byebye guide; do
    [ "$c" = "$s" ] && continue
    for st in angry old musical; do
      C=$DATA/dataset-1_${c}_normal_001.bvh
      S=$DATA/dataset-1_${s}_${st}_001.bvh
      for m in soft adain; do
        $G stylize --model "$MODEL" --content "$C" --style "$S" -o "$TMP/r.bvh" --method $m --lookahead 20 >/dev/null
        a=$($G metrics --content "$C" --style "$S" --result "$TMP/r.bvh" --trim 0 --json | mean)
        b=$($G metrics --content "$S" --style "$S" --result "$TMP/r.bvh" --trim 0 --json | mean)
        printf '%s_normal_001\t%s_%s_001\t%s\t%s\t%s\n' "$c" "$s" "$st" "$m" "$a" "$b"
      done
    done
  done
done | tee "$TMP/rows.tsv"
python3 - "$TMP/rows.tsv" <<'PY'
import sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1])]
for m in ["soft", "adain"]:
    r = [(float(x[3]), float(x[4])) for x in rows if x[2] == m]
    print(f"# {m}: {len(r)} pairs, mean vs content {sum(a for a, _ in r) / len(r):.4f}, "
          f"vs style clip {sum(b for _, b in r) / len(r):.4f}, "
          f"nearer the style clip in {sum(b < a for a, b in r)}")
PY
