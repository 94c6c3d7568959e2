#!/usr/bin/env bash
# Soak benchmark (issue 13; not a CI test): one gestyle-server under a
# steady load of streams for a long time. The bundled load client runs once
# per interval (each run opens --streams streams for the interval, then
# closes them), so every interval is a fresh set of streams on the same
# server process. Reports the server's RSS (VmRSS of /proc/PID/status) at
# the start and, per interval, its peak while the streams ran (sampled every
# second: the footprint under load) and its value once they had ended; the
# growth of the peak from the first interval (the warm baseline) to the
# last in % (goal: under 2%), and each interval's latency p99 as the load
# client measured it. The peak, not the value after an interval, is the
# measure: the server gives free pages back once its streams have ended
# (--malloc-trim-interval), so the value after an interval is either the
# load's or the idle one, by a second's race.
#
#   bench/soak.sh [--streams 1000] [--duration 600] [--interval 60]
#                 [--chunk 1] [--fps 60] [--build build] [--out DIR]
#                 [--model M.safetensors | --random-init SEED]
#                 [-- extra gestyle-server flags]
#
# Defaults: 1000 streams for 10 minutes, one load run per minute, a
# deterministic random model (memory does not depend on the weights; give
# --model to soak the real one). Exit status 0 when the growth is under
# 2% and every interval delivered its streams, 1 otherwise, 2 for usage.
set -euo pipefail

streams=1000
duration=600
interval=60
chunk=1
fps=60
build=build
out=""
model_args=(--random-init=7)
server_extra=()

usage() { sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --streams) streams="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --interval) interval="$2"; shift 2 ;;
    --chunk) chunk="$2"; shift 2 ;;
    --fps) fps="$2"; shift 2 ;;
    --build) build="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --model) model_args=(--model="$2"); shift 2 ;;
    --random-init) model_args=(--random-init="$2"); shift 2 ;;
    --) shift; server_extra=("$@"); break ;;
    -h|--help) usage ;;
    *) echo "soak.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in streams duration interval chunk fps; do
  if ! [[ "${!v}" =~ ^[0-9]+$ ]] || [[ "${!v}" -eq 0 ]]; then
    echo "soak.sh: --$v: '${!v}' is not a positive whole number" >&2
    exit 2
  fi
done
if (( interval > duration )); then
  echo "soak.sh: --interval ($interval) is longer than --duration ($duration)" >&2
  exit 2
fi

root="$(cd "$(dirname "$0")/.." && pwd)"
server_bin="$root/$build/server/gestyle-server"
client_bin="$root/$build/client/gestyle-client"
style="$root/data/bandai-namco-1/styles/dataset-1_bye_happy_001.bvh"
for f in "$server_bin" "$client_bin" "$style"; do
  [[ -e "$f" ]] || { echo "soak.sh: $f is missing (build first)" >&2; exit 2; }
done
[[ -n "$out" ]] || out="$(mktemp -d /tmp/gestyle-soak.XXXXXX)"
mkdir -p "$out"

"$server_bin" --listen=127.0.0.1:0 --metrics-listen= --styles-dir= \
  --max-streams=$((streams + 64)) "${model_args[@]}" "${server_extra[@]}" \
  >"$out/server.out" 2>"$out/server.log" &
server_pid=$!
cleanup() {
  if kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
}
trap cleanup EXIT

port=""
for _ in $(seq 1 300); do
  port="$(sed -n 's/.*"event":"listening".*"port":\([0-9]*\).*/\1/p' \
    "$out/server.out")"
  [[ -n "$port" ]] && break
  kill -0 "$server_pid" 2>/dev/null || {
    echo "soak.sh: the server exited; see $out/server.log" >&2; exit 1; }
  sleep 0.1
done
[[ -n "$port" ]] || { echo "soak.sh: the server did not start" >&2; exit 1; }

rss_kb() { awk '/^VmRSS:/ {print $2}' "/proc/$server_pid/status"; }

rss_start="$(rss_kb)"
runs=$((duration / interval))
echo "soak: server pid $server_pid on port $port, $streams streams," \
     "$runs x ${interval}s, chunk $chunk, $fps fps; output in $out"
printf '%-8s %10s %10s %10s %12s %10s %8s %8s\n' interval p50_ms p99_ms \
  max_ms delivered ok_streams peak_MB end_MB
peak_base=""
peak=""
failed=0
for ((k = 1; k <= runs; ++k)); do
  json="$out/interval_$k.json"
  # The interval's peak RSS, sampled every second while the client runs.
  (
    high=0
    while kill -0 "$server_pid" 2>/dev/null; do
      now="$(rss_kb)" || break
      if (( now > high )); then high=$now; echo "$high" >"$out/peak_$k"; fi
      sleep 1
    done
  ) &
  sampler=$!
  if ! "$client_bin" load --server "127.0.0.1:$port" --streams "$streams" \
      --duration "$interval" --fps "$fps" --chunk "$chunk" --style "$style" \
      --json "$json" --quiet >"$out/interval_$k.txt" 2>&1; then
    echo "soak.sh: interval $k: the load client failed (see" \
         "$out/interval_$k.txt)" >&2
    failed=1
  fi
  kill -0 "$server_pid" 2>/dev/null || {
    echo "soak.sh: the server died in interval $k" >&2; exit 1; }
  rss="$(rss_kb)"
  kill "$sampler" 2>/dev/null || true
  wait "$sampler" 2>/dev/null || true
  peak="$(cat "$out/peak_$k" 2>/dev/null || echo "$rss")"
  (( rss > peak )) && peak=$rss
  [[ -n "$peak_base" ]] || peak_base="$peak"
  if [[ -s "$json" ]]; then
    read -r p50 p99 max delivered ok < <(python3 - "$json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
l = r["latency_ms"]
print(l["p50"], l["p99"], l["max"], r["frames"]["delivered_ratio"],
      r["streams"]["ok"])
EOF
)
    printf '%-8s %10.2f %10.2f %10.2f %11.4f%% %10s %8.1f %8.1f\n' "$k" \
      "$p50" "$p99" "$max" "$(python3 -c "print(100*$delivered)")" "$ok" \
      "$(python3 -c "print($peak/1024)")" "$(python3 -c "print($rss/1024)")"
    [[ "$ok" -eq "$streams" ]] || failed=1
  else
    printf '%-8s %10s %10s %10s %12s %10s %8.1f %8.1f\n' "$k" - - - - - \
      "$(python3 -c "print($peak/1024)")" "$(python3 -c "print($rss/1024)")"
    failed=1
  fi
done
rss_end="$(rss_kb)"
if python3 - "$rss_start" "$peak_base" "$peak" "$rss_end" <<'EOF'
import sys
start, base, last, end = (int(v) for v in sys.argv[1:])
growth = 100.0 * (last - base) / base
print(f"rss: {start / 1024:.1f} MB at start (idle); peak under load "
      f"{base / 1024:.1f} MB in the first interval, {last / 1024:.1f} MB in "
      f"the last; {end / 1024:.1f} MB at the end")
print(f"peak rss growth after the first interval: {growth:+.2f}% (goal under "
      f"2%)")
sys.exit(0 if growth < 2.0 else 1)
EOF
then
  rss_ok=0
else
  rss_ok=1
fi
exit $(( failed || rss_ok ))
