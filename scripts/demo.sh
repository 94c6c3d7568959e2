#!/usr/bin/env bash
# The README's main command: installs dependencies, builds, starts
# gestyle-server on the shipped default model with the bundled styles,
# streams a bundled "normal" gesture through gestyle-client in two styles,
# scores each result (gestyle metrics), stylizes it again through the
# Python client (pip-installed into out/.venv), writes the results (BVH, a
# side-by-side viewer page of content, results and style clips, a
# pose-distance plot) under out/, prints where they are and the latencies,
# and stops the server.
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
  PORT=$(sed -n 's/.*"event":"listening".*"port":\([0-9]*\).*/\1/p' "$OUT/server.out")
  [ -n "$PORT" ] && break
  kill -0 "$SERVER" 2>/dev/null || { cat "$LOG"; echo "gestyle-server failed to start"; exit 1; }
  sleep 0.1
done
[ -n "$PORT" ] || { echo "gestyle-server did not report its port"; exit 1; }
echo "gestyle-server on 127.0.0.1:$PORT (model $(sed -n 's/.*"event":"listening".*"model":"\([^"]*\)".*"styles":\([0-9]*\).*/\1, \2 styles/p' "$OUT/server.out"))"

RESULTS=()
STYLE_ARGS=()
for entry in "${STYLES[@]}"; do
  name=${entry%%:*}
  clip=${entry#*:}
  result=$OUT/bye_normal_as_$name.bvh
  echo
  echo "== stylizing $(basename "$CONTENT") as '$name' (lookahead $LOOKAHEAD tokens)"
  build/client/gestyle-client stylize --server "127.0.0.1:$PORT" --in "$CONTENT" \
    --style-bvh "$clip" --lookahead "$LOOKAHEAD" -o "$result"
  RESULTS+=("$result")
  STYLE_ARGS+=(--style "$clip")
  echo "-- scores of the '$name' result (gestyle metrics)"
  build/cli/gestyle metrics --content "$CONTENT" --style "$clip" --result "$result" ||
    echo "(no scores: see the message above)"
done

# The Python client as a user installs it: the gestyle package from
# client/python, pip-installed offline into a venv over Debian's grpcio,
# protobuf and numpy (in out/.venv); it names a bundled style as the server
# registered it.
echo
echo "== the Python client: pip install client/python into $OUT/.venv"
VENV=$OUT/.venv
[ -x "$VENV/bin/python" ] || /usr/bin/python3 -m venv --system-site-packages "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check \
  --no-build-isolation --no-index client/python
"$VENV/bin/python" - "127.0.0.1:$PORT" "$CONTENT" "$LOOKAHEAD" "$OUT" <<'EOF'
import sys
import gestyle

address, content, lookahead, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
client = gestyle.Client(address)
clip = gestyle.bvh.read(content)
ready = []
poses = list(client.stylize(clip.poses(), style="dataset-1_bye_old_001",
                            skeleton=clip, lookahead=lookahead,
                            on_ready=ready.append))
with open(f"{out}/bye_normal_as_old_python.bvh", "w") as f:
    f.write(clip.with_poses(poses).text())
print(f"stylize: streamed {len(poses)} poses at {ready[0].input_fps:g} fps as "
      f"'old', server latency {ready[0].latency_frames} frames (lookahead "
      f"{lookahead}) -> {out}/bye_normal_as_old_python.bvh")
with open(f"{out}/bye_normal_as_happy_python.bvh", "w") as f:
    f.write(client.stylize_clip(content=clip, style="dataset-1_bye_happy_001"))
print(f"stylize_clip: the whole clip as 'happy' in one call -> "
      f"{out}/bye_normal_as_happy_python.bvh")
EOF

echo
VIEW_ARGS=(--plot "$OUT/pose_distance.svg")
# The content input, its results in the order of the style clips, and the
# style clips themselves: the page labels each by its role.
if build/cli/gestyle view "$CONTENT" "${RESULTS[@]}" "${STYLE_ARGS[@]}" \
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
