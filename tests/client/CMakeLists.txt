# Client tests: unit tests of the client library (no server), and
# integration tests that run gestyle-client and the Python client against a
# live gestyle-server.
find_package(nlohmann_json 3 REQUIRED)

add_executable(gestyle_client_test
  endpoints_test.cc
  ghz_report_test.cc
  latency_test.cc
  resume_test.cc
  rig_flags_test.cc
  server_metrics_test.cc
  style_library_test.cc
  wire_test.cc
)
target_link_libraries(gestyle_client_test PRIVATE gestyle_client_lib
  gestyle_testing nlohmann_json::nlohmann_json GTest::gtest_main GTest::gmock)
gtest_discover_tests(gestyle_client_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS client)

if(TARGET gestyle-server)
  add_executable(gestyle_client_integration_test
    client_integration_test.cc
    load_sweep_test.cc
  )
  target_include_directories(gestyle_client_integration_test PRIVATE
    ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(gestyle_client_integration_test PRIVATE
    GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>"
    GESTYLE_CLIENT_BIN="$<TARGET_FILE:gestyle-client>"
    GESTYLE_PYTHON="${GESTYLE_PYTHON}"
    GESTYLE_PYTHON_CLIENT_DIR="${GESTYLE_PYTHON_CLIENT_DIR}")
  target_link_libraries(gestyle_client_integration_test PRIVATE gestyle_core
    gestyle_testing gestyle_testing_process gestyle_testing_rig
    nlohmann_json::nlohmann_json absl::status absl::statusor absl::strings
    GTest::gtest_main GTest::gmock)
  # The test runs these; building it builds them.
  add_dependencies(gestyle_client_integration_test gestyle-server gestyle-client)
  if(TARGET gestyle_python_client)
    add_dependencies(gestyle_client_integration_test gestyle_python_client)
  endif()
  gtest_discover_tests(gestyle_client_integration_test DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS integration TIMEOUT 60)

  # Several servers on loopback: shared and separate style banks, replicas
  # killed or drained mid-stream, TLS and tokens (openssl makes the
  # certificates).
  add_executable(gestyle_replicas_test replicas_test.cc)
  target_compile_definitions(gestyle_replicas_test PRIVATE
    GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>"
    GESTYLE_CLIENT_BIN="$<TARGET_FILE:gestyle-client>"
    GESTYLE_PYTHON="${GESTYLE_PYTHON}"
    GESTYLE_PYTHON_CLIENT_DIR="${GESTYLE_PYTHON_CLIENT_DIR}")
  target_link_libraries(gestyle_replicas_test PRIVATE gestyle_core
    gestyle_testing gestyle_testing_process nlohmann_json::nlohmann_json
    absl::status absl::statusor absl::strings GTest::gtest_main GTest::gmock)
  add_dependencies(gestyle_replicas_test gestyle-server gestyle-client)
  if(TARGET gestyle_python_client)
    add_dependencies(gestyle_replicas_test gestyle_python_client)
  endif()
  gtest_discover_tests(gestyle_replicas_test DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS integration TIMEOUT 60)

  # The Python package as a user installs it: a fresh venv
  # (--system-site-packages), pip install --no-build-isolation --no-index,
  # then Client against a live gestyle-server. Fails (never skips) when the
  # venv or the install fails.
  set(gestyle_venv_python ${GESTYLE_PYTHON})
  if(NOT gestyle_venv_python)
    set(gestyle_venv_python /usr/bin/python3)
  endif()
  add_test(NAME gestyle_python_package_test
    COMMAND ${gestyle_venv_python}
            ${CMAKE_CURRENT_SOURCE_DIR}/python_package_test.py
            --source-dir ${CMAKE_SOURCE_DIR}
            --server-bin $<TARGET_FILE:gestyle-server>
            --python ${gestyle_venv_python})
  set_tests_properties(gestyle_python_package_test PROPERTIES
    LABELS "integration;python" TIMEOUT 300)
else()
  message(STATUS "Client integration tests skipped: no gestyle-server target")
endif()

# The Python package's tests that need no server (fps snapping, the BVH
# reader), on the package as CMake lays it out.
if(TARGET gestyle_python_client)
  add_test(NAME gestyle_python_unit_test
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${GESTYLE_PYTHON_CLIENT_DIR}
            ${GESTYLE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python_package_test.py
            --unit-only --source-dir ${CMAKE_SOURCE_DIR})
  set_tests_properties(gestyle_python_unit_test PROPERTIES
    LABELS "client;python" TIMEOUT 60)
  # The playout buffer (gestyle.Playout): on a fake clock, and against a
  # live gestyle-server that every pose comes through once and in order.
  add_test(NAME gestyle_python_playout_test
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${GESTYLE_PYTHON_CLIENT_DIR}
            ${GESTYLE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/playout_test.py)
  set_tests_properties(gestyle_python_playout_test PROPERTIES
    LABELS "client;python" TIMEOUT 60)
  if(TARGET gestyle-server)
    add_test(NAME gestyle_python_playout_live_test
      COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${GESTYLE_PYTHON_CLIENT_DIR}
              ${GESTYLE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/playout_test.py
              --server-bin $<TARGET_FILE:gestyle-server> LiveServerTest)
    set_tests_properties(gestyle_python_playout_live_test PROPERTIES
      LABELS "integration;python" TIMEOUT 120)
  endif()
endif()
