#!/usr/bin/env bash
# The README's main command: installs dependencies, builds, starts
# gestyle-server on the shipped default model with the bundled styles,
# streams a bundled "normal" gesture through gestyle-client in two styles,
# writes the results (BVH, a side-by-side viewer page, a pose-distance plot)
# under out/, prints where they are and the latencies, and stops the server.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
# GESTYLE_DEMO_MODEL_ARGS lets CI-less checkouts without the shipped model
# run the demo on a random model, e.g. GESTYLE_DEMO_MODEL_ARGS=--random-init=1.
MODEL_ARGS=${GESTYLE_DEMO_MODEL_ARGS:---model=$ROOT/models/default.safetensors}
LOOKAHEAD=${GESTYLE_DEMO_LOOKAHEAD:-4}

bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target gestyle gestyle-server gestyle-client \
  $(cmake --build build --target help | grep -q '^gestyle_viewer:' && echo gestyle_viewer)

OUT=$ROOT/out
mkdir -p "$OUT"
CONTENT=data/bandai-namco-1/content/dataset-1_bye_normal_001.bvh
STYLES=(happy:data/bandai-namco-1/styles/dataset-1_bye_happy_001.bvh
        old:data/bandai-namco-1/styles/dataset-1_bye_old_001.bvh)

LOG=$OUT/server.log
build/server/gestyle-server --listen=127.0.0.1:0 --metrics-listen= \
  "$MODEL_ARGS" --styles-dir="$ROOT/data/bandai-namco-1/styles" >"$OUT/server.out" 2>"$LOG" &
SERVER=$!
stop_server() {
  if kill -0 "$SERVER" 2>/dev/null; then
    kill -TERM "$SERVER" && wait "$SERVER" || true
  fi
}
trap stop_server EXIT

PORT=""
for _ in $(seq 1 300); do
  PORT=$(sed -n 's/^gestyle-server listening on port \([0-9]*\).*/\1/p' "$OUT/server.out")
  [ -n "$PORT" ] && break
  kill -0 "$SERVER" 2>/dev/null || { cat "$LOG"; echo "gestyle-server failed to start"; exit 1; }
  sleep 0.1
done
[ -n "$PORT" ] || { echo "gestyle-server did not report its port"; exit 1; }
echo "gestyle-server on 127.0.0.1:$PORT ($(head -1 "$OUT/server.out" | sed 's/.*(\(.*\))/\1/'))"

RESULTS=()
LABELS=normal
for entry in "${STYLES[@]}"; do
  name=${entry%%:*}
  clip=${entry#*:}
  result=$OUT/bye_normal_as_$name.bvh
  echo
  echo "== stylizing $(basename "$CONTENT") as '$name' (lookahead $LOOKAHEAD tokens)"
  build/client/gestyle-client stylize --server "127.0.0.1:$PORT" --in "$CONTENT" \
    --style-bvh "$clip" --lookahead "$LOOKAHEAD" -o "$result"
  RESULTS+=("$result")
  LABELS=$LABELS,$name
done

echo
VIEW_ARGS=(--plot "$OUT/pose_distance.svg")
if build/cli/gestyle view "$CONTENT" "${RESULTS[@]}" --labels "$LABELS" \
     -o "$OUT/view.html" "${VIEW_ARGS[@]}"; then
  echo "viewer page: $OUT/view.html (open it in any browser)"
else
  echo "(no viewer page: see the message above)"
fi

stop_server
trap - EXIT
echo
echo "results are in $OUT/:"
ls -1 "$OUT" | sed 's/^/  /'
