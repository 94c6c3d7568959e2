#!/usr/bin/env bash
# Load sweep (issue 15; not a CI test): the largest number of concurrent
# streams one gestyle-server serves within the latency target, for the real
# path and for --echo (the same reactor, read and write discipline,
# coalescing and message sizes with no model work: the transport's
# ceiling), at each chunk size. The bundled load client runs co-located.
#
#   bench/load_sweep.sh [--chunks "1 8"] [--modes "real echo"]
#                       [--duration 20] [--p99-ms 20] [--start 200]
#                       [--max 4000] [--resolution 50] [--warmup 1500]
#                       [--build build] [--out DIR] [--echo-work-us US]
#                       [--repeat 1] [-- extra gestyle-server flags]
#
# A run complies when the load client's p99 latency beyond the
# algorithmic one is <= --p99-ms, no stream ended in error and >= 99.9% of
# the frames sent came back. A point is --repeat runs, and complies when
# more than half of them do: near the edge one run's p99 varies several-fold
# with the VM's scheduling, and the majority (for an odd count, the median
# run) is what the searches below can trust. For each mode and chunk the
# count doubles from --start until a point fails, then bisects to
# --resolution streams; the modes' searches take turns, one point each, on
# servers running side by side, so that both see the same minutes of the
# VM, whose speed drifts. Each run is a fresh load run of --duration
# seconds on one server per mode (the bundled default model and styles).
# Each server first serves one unmeasured 5 s run of --warmup streams: a
# process's first touch of a page costs ~8 us on this VM, so a cold server
# opens a stream in ~2 ms instead of ~0.2 ms (BM_StreamSessionCreate); the
# sweep measures a server that has run before, and the warm-up's own
# figures are kept in OUT. Prints every run (p50, p99, p99.9, server and
# client CPU, the server's peak resident memory during the run (VmRSS of
# /proc/PID/status, sampled every 0.2 s: what a memory limit must cover),
# the server's own stage p99s) and a summary with the largest
# compliant counts and the ratio real / echo. With --echo-work-us the echo
# server also spends US microseconds of thread CPU time per frame where the
# model would run: the ceiling of a model of that cost (say, the bench's
# per-frame figure).
# Exit status 0 when every search ran, 2 for usage.
set -euo pipefail

chunks="1 8"
modes="real echo"
duration=20
p99_ms=20
start=200
max=4000
resolution=50
warmup=1500
build=build
out=""
server_extra=()
echo_work_us=0
repeat=1

usage() { sed -n '2,33p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --chunks) chunks="$2"; shift 2 ;;
    --modes) modes="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --p99-ms) p99_ms="$2"; shift 2 ;;
    --start) start="$2"; shift 2 ;;
    --max) max="$2"; shift 2 ;;
    --resolution) resolution="$2"; shift 2 ;;
    --warmup) warmup="$2"; shift 2 ;;
    --build) build="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --echo-work-us) echo_work_us="$2"; shift 2 ;;
    --repeat) repeat="$2"; shift 2 ;;
    --) shift; server_extra=("$@"); break ;;
    -h|--help) usage ;;
    *) echo "load_sweep.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in duration p99_ms start max resolution warmup repeat; do
  if ! [[ "${!v}" =~ ^[0-9]+$ ]] || [[ "${!v}" -eq 0 ]]; then
    echo "load_sweep.sh: --${v//_/-}: '${!v}' is not a positive whole number" >&2
    exit 2
  fi
done
[[ "$echo_work_us" =~ ^[0-9]+(\.[0-9]+)?$ ]] || {
  echo "load_sweep.sh: --echo-work-us: '$echo_work_us' is not a number of microseconds" >&2
  exit 2; }
for m in $modes; do
  [[ "$m" == real || "$m" == echo ]] || {
    echo "load_sweep.sh: --modes: '$m' is neither real nor echo" >&2; exit 2; }
done
for c in $chunks; do
  [[ "$c" =~ ^[0-9]+$ && "$c" -ge 1 ]] || {
    echo "load_sweep.sh: --chunks: '$c' is not a positive whole number" >&2
    exit 2; }
done

root="$(cd "$(dirname "$0")/.." && pwd)"
[[ "$build" == /* ]] || build="$root/$build"  # relative to the source tree
server_bin="$build/server/gestyle-server"
client_bin="$build/client/gestyle-client"
for f in "$server_bin" "$client_bin"; do
  [[ -x "$f" ]] || { echo "load_sweep.sh: $f is missing (build first)" >&2; exit 2; }
done
[[ -n "$out" ]] || out="$(mktemp -d /tmp/gestyle-sweep.XXXXXX)"
mkdir -p "$out"

declare -A server_pid port metrics_port
stop_servers() {
  local mode pid
  for mode in "${!server_pid[@]}"; do
    pid="${server_pid[$mode]}"
    if kill -0 "$pid" 2>/dev/null; then
      kill -TERM "$pid" 2>/dev/null || true
      wait "$pid" 2>/dev/null || true
    fi
    unset "server_pid[$mode]"
  done
}
trap stop_servers EXIT

# Starts a server for `mode` and sets port[mode] and metrics_port[mode].
start_server() {
  local mode="$1" flags=() p="" m=""
  [[ "$mode" == echo ]] && flags+=(--echo --echo-work-us="$echo_work_us")
  "$server_bin" --listen=127.0.0.1:0 --metrics-listen=127.0.0.1:0 \
    --max-streams=$(( (max > warmup ? max : warmup) + 64 )) "${flags[@]}" "${server_extra[@]}" \
    >"$out/server-$mode.out" 2>"$out/server-$mode.log" &
  server_pid[$mode]=$!
  for _ in $(seq 1 600); do
    p="$(sed -n 's/.*"event":"listening".*"port":\([0-9]*\).*/\1/p' \
      "$out/server-$mode.out")"
    m="$(sed -n 's/.*"event":"metrics_listening".*"port":\([0-9]*\).*/\1/p' \
      "$out/server-$mode.out")"
    if [[ -n "$p" && -n "$m" ]]; then
      port[$mode]="$p"; metrics_port[$mode]="$m"
      return 0
    fi
    kill -0 "${server_pid[$mode]}" 2>/dev/null || {
      echo "load_sweep.sh: the $mode server exited; see $out/server-$mode.log" >&2
      exit 1; }
    sleep 0.1
  done
  echo "load_sweep.sh: the $mode server did not start" >&2
  exit 1
}

# Runs a point once; prints its row and returns 0 when the run complies.
run_once() {
  local mode="$1" chunk="$2" streams="$3" run="$4"
  local name="$out/$mode-chunk$chunk-$streams"
  (( repeat > 1 )) && name+="-run$run"
  local json="$name.json"
  "$client_bin" load --server "127.0.0.1:${port[$mode]}" --streams "$streams" \
    --duration "$duration" --chunk "$chunk" \
    --server-metrics "127.0.0.1:${metrics_port[$mode]}" --json "$json" --quiet \
    >"$name.txt" 2>&1 &
  local client=$! rss_kb=0 now
  while kill -0 "$client" 2>/dev/null; do
    now="$(awk '/^VmRSS:/ {print $2}' "/proc/${server_pid[$mode]}/status" 2>/dev/null || echo 0)"
    (( ${now:-0} > rss_kb )) && rss_kb="$now"
    sleep 0.2
  done
  wait "$client" || true
  python3 - "$json" "$mode" "$chunk" "$streams" "$p99_ms" "$rss_kb" <<'EOF'
import json, os, sys
path, mode, chunk, streams, target, rss_kb = sys.argv[1:]
if not os.path.exists(path) or os.path.getsize(path) == 0:
    print(f"{mode:5} {chunk:>5} {streams:>7}   (no report: see {path[:-5]}.txt)")
    sys.exit(1)
r = json.load(open(path))
lat = r["latency_ms"]
delivered = r["frames"]["delivered_ratio"]
errors = sum(r["errors"].values()) if isinstance(r["errors"], dict) else 0
errors += r["delivery"]["protocol_errors"] if "protocol_errors" in r.get("delivery", {}) else 0
ok = lat["p99"] <= float(target) and errors == 0 and delivered >= 0.999
server = r.get("server") or {}
stages = server.get("stage_ms", {})
stage = " ".join(f"{k}={stages[k]['p99']:.2f}" for k in
                 ("queued", "model", "write_wait", "write", "total") if k in stages)
print(f"{mode:5} {chunk:>5} {streams:>7} {100 * delivered:9.3f} {errors:6d} "
      f"{lat['p50']:8.2f} {lat['p99']:8.2f} {lat['p999']:8.2f} "
      f"{server.get('cpu_cores', 0):7.2f} "
      f"{r['client_cpu_seconds'] / r['wall_seconds']:7.2f} "
      f"{int(rss_kb) / 1024:7.0f}  "
      f"{'yes' if ok else 'no ':3}  {stage}")
sys.exit(0 if ok else 1)
EOF
}

# Runs a point --repeat times; returns 0 when more than half complied.
run_point() {
  local passed=0 run
  for (( run = 1; run <= repeat; ++run )); do
    if run_once "$@" "$run"; then passed=$(( passed + 1 )); fi
  done
  (( repeat > 1 )) && echo "      -> $passed of $repeat runs complied"
  (( passed * 2 > repeat ))
}

declare -A best
echo "load_sweep: ${repeat} x ${duration}s per point, target p99 <= ${p99_ms} ms beyond" \
     "the algorithmic latency, 0 errors, >= 99.9% delivered; echo spends" \
     "${echo_work_us} us per frame; output in $out"
printf '%-5s %5s %7s %9s %6s %8s %8s %8s %7s %7s %7s  %-3s  %s\n' mode chunk \
  streams deliv% errors p50_ms p99_ms p999_ms srv_cpu cli_cpu rss_mb ok \
  "server stage p99 (ms)"
# Both servers run side by side, and the modes' searches take turns, one
# point each: this VM's speed drifts over minutes (a count that complies in
# one quarter of an hour may miss by a factor of two in the next), and a
# ratio of counts measured an hour apart would mostly measure that.
for mode in $modes; do
  start_server "$mode"
  "$client_bin" load --server "127.0.0.1:${port[$mode]}" --streams "$warmup" \
    --duration 5 --chunk 8 --json "$out/$mode-warmup.json" --quiet \
    >"$out/$mode-warmup.txt" 2>&1 || true
done
declare -A good bad next  # next[mode]: its search's next count, 0 once done
searching() {
  local mode
  for mode in $modes; do (( next[$mode] > 0 )) && return 0; done
  return 1
}
for chunk in $chunks; do
  for mode in $modes; do good[$mode]=0; bad[$mode]=0; next[$mode]="$start"; done
  while searching; do
    for mode in $modes; do
      n="${next[$mode]}"
      (( n > 0 )) || continue
      if run_point "$mode" "$chunk" "$n"; then good[$mode]="$n"; else bad[$mode]="$n"; fi
      if (( bad[$mode] == 0 )); then
        # Growing: double until a point fails (or --max complies).
        next[$mode]=$(( n >= max ? 0 : (n * 2 > max ? max : n * 2) ))
      elif (( bad[$mode] - good[$mode] > resolution )); then
        # Bisecting between the last good and the first bad count.
        next[$mode]=$(( (good[$mode] + bad[$mode]) / 2 ))
      else
        next[$mode]=0
      fi
    done
  done
  for mode in $modes; do best["$mode,$chunk"]="${good[$mode]}"; done
done
stop_servers

echo
echo "largest compliant stream count (0: not even --start complied):"
for chunk in $chunks; do
  line="  chunk $chunk:"
  for mode in $modes; do line+=" $mode ${best[$mode,$chunk]}"; done
  if [[ -n "${best[real,$chunk]:-}" && -n "${best[echo,$chunk]:-}" &&
        "${best[echo,$chunk]}" -gt 0 ]]; then
    line+="$(python3 -c "print(f', real/echo {${best[real,$chunk]} / ${best[echo,$chunk]}:.0%}')")"
  fi
  echo "$line"
done
