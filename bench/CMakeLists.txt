# Google Benchmark suite of the runtime: `build/bench/gestyle_bench`, one
# binary: the end-to-end benchmarks (stream_bench.cc), the stages' and
# layers' (layer_bench.cc), and the workload they share (workload.h). The
# benchmarks register themselves, in this order of files.
find_package(benchmark REQUIRED)
add_executable(gestyle_bench
  main.cc
  stream_bench.cc
  layer_bench.cc
  workload.cc
)
target_include_directories(gestyle_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(gestyle_bench PRIVATE gestyle_core benchmark::benchmark)
target_compile_definitions(gestyle_bench PRIVATE
  GESTYLE_BUNDLED_DIR="${GESTYLE_BUNDLED_DIR}")
