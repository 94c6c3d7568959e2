# libFuzzer targets (clang only). Run by scripts/test.sh for a bounded time
# with the bundled clips as the seed corpus.
function(gestyle_fuzzer name)
  add_executable(${name} ${ARGN})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE gestyle_core)
endfunction()

gestyle_fuzzer(bvh_fuzz bvh_fuzz.cc)
gestyle_fuzzer(safetensors_fuzz safetensors_fuzz.cc)
