include(GoogleTest)

# Test-only helpers (data paths, fixtures); paths come from compile
# definitions so tests never depend on the working directory.
add_library(gestyle_testing INTERFACE)
target_include_directories(gestyle_testing INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(gestyle_testing INTERFACE
  GESTYLE_DATA_DIR="${GESTYLE_DATA_DIR}"
  GESTYLE_BUNDLED_DIR="${GESTYLE_BUNDLED_DIR}"
  GESTYLE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  GESTYLE_BINARY_DIR="${CMAKE_BINARY_DIR}")

# Child processes (servers, CLIs) for integration tests.
add_library(gestyle_testing_process STATIC testing/process.cc)
target_link_libraries(gestyle_testing_process PUBLIC gestyle_testing
                      absl::status absl::statusor absl::strings)

# Bundled clips re-expressed on other rigs (the retargeting tests).
add_library(gestyle_testing_rig STATIC testing/rig_variants.cc
            testing/rig_families.cc)
target_link_libraries(gestyle_testing_rig PUBLIC gestyle_testing gestyle_core)

# ThreadSanitizer builds (GESTYLE_TSAN): Debian's Abseil is not
# instrumented, so every test executable carries the shim that tells TSan
# about absl::Mutex, CondVar and Notification (sanitizers/tsan_absl_sync.cc).
if(GESTYLE_TSAN)
  add_library(gestyle_tsan_sync OBJECT sanitizers/tsan_absl_sync.cc)
  target_link_libraries(gestyle_tsan_sync PUBLIC absl::synchronization
                        absl::time protobuf::libprotobuf gRPC::grpc
                        ${CMAKE_DL_LIBS})
endif()
function(gestyle_tsan_sync target)
  if(GESTYLE_TSAN)
    target_link_libraries(${target} PRIVATE gestyle_tsan_sync)
  endif()
endfunction()
# The process tests start the server executable of the same build, so in a
# TSan build it carries the shim too: without it, every absl::Mutex hand-over
# inside the spawned server is reported as a race and the server exits
# before it serves.
gestyle_tsan_sync(gestyle-server)

# One test binary per area keeps link time low on a 2-core machine.
function(gestyle_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gestyle_core gestyle_testing
                        GTest::gtest_main GTest::gmock)
  gestyle_tsan_sync(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS core)
endfunction()

gestyle_test(gestyle_motion_test
  core/motion/bvh_test.cc
  core/motion/dataset_names_test.cc
  core/motion/kinematics_test.cc
  core/motion/pose_distance_test.cc
  core/motion/representation_test.cc
  core/motion/resample_test.cc
  core/motion/rig_automap_test.cc
  core/motion/rig_profiles_test.cc
  core/motion/rig_test.cc
  core/motion/rotation_test.cc
  core/motion/skeleton_test.cc
)
target_link_libraries(gestyle_motion_test PRIVATE gestyle_testing_rig)

gestyle_test(gestyle_model_test
  core/atomic_file_test.cc
  core/model/autoencoder_test.cc
  core/model/kernels_test.cc
  core/model/layers_test.cc
  core/model/model_test.cc
  core/model/safetensors_test.cc
  core/model/streaming_test.cc
  core/model/style_code_test.cc
  core/model/tokens_test.cc
  core/model/transformer_test.cc
  core/text_test.cc
)

gestyle_test(gestyle_stylize_test
  core/stylize/anchor_test.cc
  core/stylize/foot_lock_test.cc
  core/stylize/pipeline_test.cc
  core/stylize/rig_automap_stylize_test.cc
  core/stylize/rig_stylize_test.cc
  core/stylize/stream_session_test.cc
  core/stylize/style_test.cc
  core/stylize/transfer_test.cc
  core/stylize/upper_body_rig_test.cc
)
target_link_libraries(gestyle_stylize_test PRIVATE gestyle_testing_rig)

# Runs the built `gestyle` tool as a user would.
find_package(nlohmann_json 3 REQUIRED)
gestyle_test(gestyle_cli_test
  cli/cli_test.cc
  cli/eval_cli_test.cc
  cli/rig_cli_test.cc
  cli/view_cli_test.cc
)
target_link_libraries(gestyle_cli_test PRIVATE nlohmann_json::nlohmann_json
                      gestyle_testing_rig)
target_compile_definitions(gestyle_cli_test PRIVATE
  GESTYLE_CLI="$<TARGET_FILE:gestyle>")
add_dependencies(gestyle_cli_test gestyle)

# The option library every binary parses with (common/options), and the
# command line of all four binaries run as a user would.
gestyle_test(gestyle_options_test
  common/options/options_test.cc
  common/command_line_test.cc
)
target_link_libraries(gestyle_options_test PRIVATE gestyle_options
                      gestyle_testing_process)
if(TARGET gestyle-train)
  set(gestyle_train_bin "$<TARGET_FILE:gestyle-train>")
else()
  set(gestyle_train_bin "")
endif()
target_compile_definitions(gestyle_options_test PRIVATE
  GESTYLE_CLI="$<TARGET_FILE:gestyle>"
  GESTYLE_CLIENT_BIN="$<TARGET_FILE:gestyle-client>"
  GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>"
  GESTYLE_TRAIN_BIN="${gestyle_train_bin}"
  GESTYLE_DEFAULT_MODEL="${GESTYLE_DEFAULT_MODEL}"
  GESTYLE_EXPECTED_VERSION="${PROJECT_VERSION}"
  GESTYLE_EXPECTED_BUILD_TYPE="${CMAKE_BUILD_TYPE}")
add_dependencies(gestyle_options_test gestyle gestyle-client gestyle-server)
if(TARGET gestyle-train)
  add_dependencies(gestyle_options_test gestyle-train)
endif()

# The progress bar every long command shows (common/progress).
gestyle_test(gestyle_progress_test common/progress/progress_test.cc)
target_link_libraries(gestyle_progress_test PRIVATE gestyle_progress)

# Metrics, protocol and the `gestyle eval` / `gestyle metrics` commands.
gestyle_test(gestyle_eval_test
  eval/dtw_test.cc
  eval/metrics_test.cc
  eval/protocol_test.cc
  eval/quality_test.cc
  eval/style_judge_test.cc
)
target_link_libraries(gestyle_eval_test PRIVATE gestyle_eval
                      nlohmann_json::nlohmann_json)
target_compile_definitions(gestyle_eval_test PRIVATE
  GESTYLE_CLI="$<TARGET_FILE:gestyle>")
add_dependencies(gestyle_eval_test gestyle)

# Service tests: an in-process server on a loopback port.
add_executable(gestyle_server_test
  server/log_test.cc
  server/metrics_auth_test.cc
  server/service_test.cc
  server/style_registry_test.cc
  server/worker_pool_test.cc
)
target_link_libraries(gestyle_server_test PRIVATE gestyle_server_lib gestyle_client_lib
                      gestyle_testing gestyle_testing_rig GTest::gtest_main
                      GTest::gmock)
target_compile_definitions(gestyle_server_test PRIVATE
  GESTYLE_EXPECTED_VERSION="${PROJECT_VERSION}")
gestyle_tsan_sync(gestyle_server_test)
gtest_discover_tests(gestyle_server_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS server)

# The stream's output queue on its own: no gRPC, no server.
add_executable(gestyle_output_queue_test server/output_queue_test.cc)
target_link_libraries(gestyle_output_queue_test PRIVATE gestyle_server_lib
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(gestyle_output_queue_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS server)

# The malloc_trim once the streams have ended (issue 29 item 10):
# in-process, and the flag through the server binary.
add_executable(gestyle_memory_trim_test server/memory_trim_test.cc)
target_compile_definitions(gestyle_memory_trim_test PRIVATE
  GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>")
target_link_libraries(gestyle_memory_trim_test PRIVATE gestyle_server_lib
  gestyle_testing_process nlohmann_json::nlohmann_json GTest::gtest_main
  GTest::gmock)
add_dependencies(gestyle_memory_trim_test gestyle-server)
gtest_discover_tests(gestyle_memory_trim_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS integration TIMEOUT 60)

# The server binary as a process: signals, restarts.
add_executable(gestyle_server_process_test
  server/server_process_test.cc
  server/tls_test.cc
)
target_compile_definitions(gestyle_server_process_test PRIVATE
  GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>")
target_link_libraries(gestyle_server_process_test PRIVATE gestyle_server_lib
  gestyle_testing_process GTest::gtest_main GTest::gmock)
gestyle_tsan_sync(gestyle_server_process_test)
add_dependencies(gestyle_server_process_test gestyle-server)
gtest_discover_tests(gestyle_server_process_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS integration TIMEOUT 60)

# Abuse cases of the hardening review (issue 13), each followed by a
# healthy stream: in-process servers and the server binary as a process.
add_executable(gestyle_server_abuse_test
  server/abuse_test.cc
  server/resource_bounds_test.cc
)
target_compile_definitions(gestyle_server_abuse_test PRIVATE
  GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>")
target_link_libraries(gestyle_server_abuse_test PRIVATE gestyle_server_lib
  gestyle_testing_process GTest::gtest_main GTest::gmock)
gestyle_tsan_sync(gestyle_server_abuse_test)
add_dependencies(gestyle_server_abuse_test gestyle-server)
# The in-process tests of races between a call's reactions, cancellations
# and the reaper (issue 29 items 1-3), and the tests that drive a whole
# server process with stalled and unauthenticated clients, are labelled
# `concurrency` instead of `integration`: CI runs them once more under
# ThreadSanitizer (ctest -L concurrency in the GESTYLE_TSAN build;
# scripts/test.sh). Three discoveries with complementary gtest filters, so
# that each test is listed once with its own label and timeout. (A test
# with two labels needs one LABELS pair per label: gtest_discover_tests
# splits a list value; tests/deploy.) The process tests run alone
# (RUN_SERIAL): beside them, on a loaded machine under TSan, the reaper
# test's stalled stream came out as an idle timeout.
set(gestyle_concurrency_tests
  "AbuseTest.StreamsCancelledAtTheirReadyMessageEndOnce:ResourceBoundsTest.*:ReaperTest.*")
set(gestyle_process_tests "AbuseProcessTest.*")
gtest_discover_tests(gestyle_server_abuse_test DISCOVERY_TIMEOUT 120
                     TEST_FILTER "${gestyle_concurrency_tests}"
                     PROPERTIES LABELS concurrency TIMEOUT 300)
gtest_discover_tests(gestyle_server_abuse_test DISCOVERY_TIMEOUT 120
                     TEST_FILTER "${gestyle_process_tests}"
                     PROPERTIES LABELS concurrency TIMEOUT 300 RUN_SERIAL TRUE)
gtest_discover_tests(gestyle_server_abuse_test DISCOVERY_TIMEOUT 120
                     TEST_FILTER "-${gestyle_concurrency_tests}:${gestyle_process_tests}"
                     PROPERTIES LABELS integration TIMEOUT 120)

# The wire conversions server and client share (proto/wire): no server.
add_executable(gestyle_wire_test
  proto/wire/clip_test.cc
  proto/wire/fields_test.cc
  proto/wire/joints_test.cc
  proto/wire/poses_test.cc
  proto/wire/stream_test.cc
)
target_link_libraries(gestyle_wire_test PRIVATE gestyle_wire gestyle_testing
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(gestyle_wire_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS wire)

add_subdirectory(client)
add_subdirectory(deploy)

# The viewer in headless Chromium (Debian's chromium, driven by
# playwright-core from viewer/node_modules): needs the viewer build (npm)
# and /usr/bin/chromium.
if(TARGET gestyle_viewer AND EXISTS /usr/bin/chromium)
  add_test(NAME viewer_browser_test
           COMMAND ${GESTYLE_NODE} --test --test-reporter=spec
                   ${CMAKE_CURRENT_SOURCE_DIR}/viewer/viewer.test.mjs)
  set_tests_properties(viewer_browser_test PROPERTIES
    LABELS viewer TIMEOUT 120
    ENVIRONMENT "GESTYLE_CLI=$<TARGET_FILE:gestyle>;GESTYLE_SOURCE_DIR=${CMAKE_SOURCE_DIR};GESTYLE_VIEWER_DIR=${CMAKE_BINARY_DIR}/viewer;GESTYLE_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/viewer")
  # The drawn joints against the clips' forward kinematics while playing,
  # and the foot trails; fills the built page itself, no `gestyle` needed.
  add_test(NAME viewer_motion_test
           COMMAND ${GESTYLE_NODE} --test --test-reporter=spec
                   ${CMAKE_CURRENT_SOURCE_DIR}/viewer/viewer_motion.test.mjs)
  set_tests_properties(viewer_motion_test PROPERTIES
    LABELS viewer TIMEOUT 120
    ENVIRONMENT "GESTYLE_SOURCE_DIR=${CMAKE_SOURCE_DIR};GESTYLE_VIEWER_DIR=${CMAKE_BINARY_DIR}/viewer;GESTYLE_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/viewer-motion")
endif()

# The libtorch trainer: parity with the runtime, losses, training runs.
if(Torch_FOUND)
  add_executable(gestyle_train_test
    train/data_test.cc train/losses_test.cc train/mirror_test.cc
    train/modules_test.cc train/trainer_test.cc)
  target_link_libraries(gestyle_train_test PRIVATE gestyle_train_lib
                        gestyle_testing GTest::gtest_main GTest::gmock)
  gtest_discover_tests(gestyle_train_test DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS train)
endif()

if(GESTYLE_FUZZ)
  add_subdirectory(fuzz)
endif()
