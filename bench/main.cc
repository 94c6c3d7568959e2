// gestyle_bench: the runtime's Google Benchmark suite, one binary. The end
// to end benchmarks are in stream_bench.cc, the stages' and layers' in
// layer_bench.cc, what they share in workload.h.
#include <benchmark/benchmark.h>

#include "gestyle/memory.h"

// The figures measure the computation, not the kernel's page faults
// (memory.h); the server runs with the same allocator settings.
int main(int argc, char** argv) {
  gestyle::KeepFreedMemory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
