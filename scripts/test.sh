#!/usr/bin/env bash
# The README's test command: installs dependencies, builds with warnings as
# errors, runs the whole suite, then again under ASan+UBSan, the server's
# concurrency tests under TSan, then each fuzz target for a bounded time.
# Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
JOBS=${JOBS:-$(nproc)}
# 30 s per fuzz target (60 before the TSan stage: its ~4 minutes had to fit
# CI's 50; 30 s ran 138k bvh and 2.6M safetensors inputs in the last check).
FUZZ_SECONDS=${FUZZ_SECONDS:-30}
DATA_ARGS=()
if [ -n "${GESTYLE_DATA_DIR:-}" ]; then DATA_ARGS=(-DGESTYLE_DATA_DIR="$GESTYLE_DATA_DIR"); fi

# The sanitizer builds' optimisation: RelWithDebInfo's, but with -g1 (line
# tables and function names, all a sanitizer report prints) instead of -g:
# measured on one test file under ASan, 12 % less compile time and half the
# object size, so the links and the disk traffic shrink too.
SANITIZER_OPT_FLAGS="-O2 -g1 -DNDEBUG"
stage() { echo; echo "=== $1 ($(date +%T))"; STAGE_START=$(date +%s); }
done_stage() { echo "=== $1 took $(( $(date +%s) - STAGE_START ))s"; }

stage "dependencies"
bash scripts/install-deps.sh
done_stage "dependencies"

stage "release build"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGESTYLE_WERROR=ON "${DATA_ARGS[@]}" >/dev/null
cmake --build build -j "$JOBS"
done_stage "release build"

stage "test suite"
ctest --test-dir build --output-on-failure -j "$JOBS"
done_stage "test suite"

stage "ASan+UBSan build"
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SANITIZER_OPT_FLAGS" -DGESTYLE_SANITIZE=ON -DGESTYLE_WERROR=ON -DGESTYLE_TRAIN=OFF -DGESTYLE_BENCH=OFF \
  "${DATA_ARGS[@]}" >/dev/null
cmake --build build-asan -j "$JOBS"
done_stage "ASan+UBSan build"

stage "test suite under ASan+UBSan"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  LSAN_OPTIONS=suppressions="$ROOT/tests/sanitizers/lsan.supp" \
  ctest --test-dir build-asan --output-on-failure -j "$JOBS" -LE no-sanitize
done_stage "test suite under ASan+UBSan"

# The server's concurrency tests (ctest label `concurrency`: the cancel race,
# the reaper, bounded uploads, a server process with stalled clients) once
# more under ThreadSanitizer. Only their test binary and the server it
# starts are built, with no trainer, benchmark, viewer or fuzzer.
# Debian's gRPC, protobuf and Abseil are not instrumented: their own
# accesses are not checked (ignore_noninstrumented_modules), Abseil's
# mutexes are made visible (tests/sanitizers/tsan_absl_sync.cc), and
# tests/sanitizers/tsan.supp names the gRPC frames whose hand-overs TSan
# cannot see. history_size=7 keeps the stacks of earlier accesses.
stage "TSan build (server concurrency tests)"
cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SANITIZER_OPT_FLAGS" -DGESTYLE_TSAN=ON -DGESTYLE_WERROR=ON -DGESTYLE_TRAIN=OFF -DGESTYLE_BENCH=OFF \
  -DGESTYLE_VIEWER=OFF "${DATA_ARGS[@]}" >/dev/null
cmake --build build-tsan -j "$JOBS" --target gestyle_server_abuse_test
done_stage "TSan build"

stage "concurrency tests under TSan"
TSAN_OPTIONS="halt_on_error=1 history_size=7 ignore_noninstrumented_modules=1 suppressions=$ROOT/tests/sanitizers/tsan.supp" \
  ctest --test-dir build-tsan --output-on-failure -j "$JOBS" -L concurrency
done_stage "concurrency tests under TSan"

stage "fuzz build"
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DGESTYLE_FUZZ=ON -DGESTYLE_BUILD_TESTS=ON -DGESTYLE_WERROR=ON -DGESTYLE_TRAIN=OFF \
  -DGESTYLE_VIEWER=OFF "${DATA_ARGS[@]}" >/dev/null
FUZZERS=$(cmake --build build-fuzz --target help | sed -n 's/^\([a-z_]*_fuzz\):.*/\1/p')
cmake --build build-fuzz -j "$JOBS" --target $FUZZERS
done_stage "fuzz build"

for f in $FUZZERS; do
  stage "fuzz $f for ${FUZZ_SECONDS}s"
  corpus=$(mktemp -d)
  seeds="$ROOT/tests/fuzz/seeds/${f%_fuzz}"
  [ -d "$seeds" ] && cp "$seeds"/* "$corpus"/ 2>/dev/null || true
  cp "$ROOT"/data/bandai-namco-1/*/*.bvh "$corpus"/
  log="build-fuzz/$f.log"
  if ! "build-fuzz/tests/fuzz/$f" -max_total_time="$FUZZ_SECONDS" -max_len=65536 \
      -print_final_stats=1 -artifact_prefix="build-fuzz/$f-" "$corpus" >"$log" 2>&1; then
    echo "fuzzer $f failed:"; tail -60 "$log"; exit 1
  fi
  grep -E 'stat::number_of_executed_units|stat::new_units_added' "$log"
  rm -rf "$corpus"
  done_stage "fuzz $f"
done

echo; echo "all checks passed"
