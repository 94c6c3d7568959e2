# Google Benchmark suite of the runtime: `build/bench/gestyle_bench`.
find_package(benchmark REQUIRED)
add_executable(gestyle_bench gestyle_bench.cc)
target_link_libraries(gestyle_bench PRIVATE gestyle_core benchmark::benchmark)
target_compile_definitions(gestyle_bench PRIVATE
  GESTYLE_BUNDLED_DIR="${GESTYLE_BUNDLED_DIR}")
