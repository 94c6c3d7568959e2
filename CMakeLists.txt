cmake_minimum_required(VERSION 3.25)
project(gestyle VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GESTYLE_WERROR "Treat warnings as errors (CI builds)" OFF)
option(GESTYLE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
# ThreadSanitizer for the server's concurrency tests (ctest -L concurrency);
# it cannot be combined with GESTYLE_SANITIZE (ASan), so CI builds it apart.
option(GESTYLE_TSAN "Build with ThreadSanitizer" OFF)
option(GESTYLE_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(GESTYLE_BUILD_TESTS "Build tests and benchmarks" ON)
# The sanitizer build of CI skips the benchmarks: their timings mean
# nothing under ASan, and building them there cost a minute and a half.
option(GESTYLE_BENCH "Build the benchmarks (with GESTYLE_BUILD_TESTS)" ON)
set(GESTYLE_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Directory holding the full motion data sets (bandai-namco-1/...)")
# x86-64-v3 (AVX2 + FMA) is the baseline of every machine we deploy on; the
# model's GEMMs are FMA-bound, so this is worth ~2x over the SSE2 default.
set(GESTYLE_ARCH_FLAGS "-march=x86-64-v3" CACHE STRING "Target ISA flags")

get_filename_component(GESTYLE_DATA_DIR "${GESTYLE_DATA_DIR}" ABSOLUTE)
set(GESTYLE_BUNDLED_DIR "${CMAKE_SOURCE_DIR}/data")
# The model gestyle-server serves and `gestyle` uses when given no --model.
set(GESTYLE_DEFAULT_MODEL "${CMAKE_SOURCE_DIR}/models/default.safetensors")
set(GESTYLE_DEFAULT_REALTIME_MODEL
    "${CMAKE_SOURCE_DIR}/models/realtime.safetensors")

add_compile_options(-Wall -Wextra -Wpedantic ${GESTYLE_ARCH_FLAGS})
if(GESTYLE_WERROR)
  add_compile_options(-Werror)
endif()
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  # -O3 for auto-vectorised inner loops; NDEBUG keeps asserts out of the
  # per-frame path (input validation never relies on assert).
  string(REPLACE "-O2" "-O3" CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE}")
endif()
if(GESTYLE_FUZZ)
  # Coverage instrumentation everywhere; the fuzz targets add the driver.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -g)
  add_link_options(-fsanitize=address,undefined)
elseif(GESTYLE_SANITIZE AND GESTYLE_TSAN)
  message(FATAL_ERROR "GESTYLE_SANITIZE (ASan) and GESTYLE_TSAN exclude each other: configure a build dir for each")
elseif(GESTYLE_TSAN)
  # Same warning relaxation as the ASan build: the instrumentation makes
  # GCC's -Wmaybe-uninitialized misfire.
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=thread)
elseif(GESTYLE_SANITIZE)
  # GCC's -Wmaybe-uninitialized misfires under the sanitizers' instrumentation
  # (in std::function, c10); the release build keeps the warning.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
# The API, server and client (core never links these).
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED)

add_subdirectory(core)
add_subdirectory(eval)  # offline evaluation, on core; the tools link it
add_subdirectory(common)  # the option library of the four binaries
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(cli)
add_subdirectory(client)
add_subdirectory(viewer)  # browser viewer; skipped without Node.js/npm
# The libtorch trainer is optional and offline; sanitizer and fuzz builds
# leave it out (it is slow to build and not what they check).
option(GESTYLE_TRAIN "Build the libtorch trainer when Torch is found" ON)
if(GESTYLE_TRAIN)
  find_package(Torch QUIET)
endif()
if(Torch_FOUND)
  add_subdirectory(train)
endif()

if(GESTYLE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
  if(GESTYLE_BENCH)
    add_subdirectory(bench)
  endif()
endif()
