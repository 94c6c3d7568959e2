# Checks of deploy/: the Dockerfile, the Kubernetes manifests and the
# systemd unit name only paths, scripts, images, ports and flags that exist,
# and the flags they pass start the server. YAML is read through a python3
# with PyYAML (python3-yaml).
set(GESTYLE_YAML_PYTHON "" CACHE FILEPATH
    "Python 3 with PyYAML for the deploy manifest tests (empty: detect)")
if(NOT GESTYLE_YAML_PYTHON)
  foreach(candidate /usr/bin/python3 python3)
    find_program(_gestyle_yaml_py NAMES ${candidate} NO_CACHE)
    if(_gestyle_yaml_py)
      execute_process(COMMAND ${_gestyle_yaml_py} -c "import yaml"
                      RESULT_VARIABLE _gestyle_yaml_rc OUTPUT_QUIET ERROR_QUIET)
      if(_gestyle_yaml_rc EQUAL 0)
        set(GESTYLE_YAML_PYTHON ${_gestyle_yaml_py} CACHE FILEPATH
            "Python 3 with PyYAML for the deploy manifest tests" FORCE)
        break()
      endif()
    endif()
    unset(_gestyle_yaml_py)
  endforeach()
endif()

add_executable(gestyle_deploy_test deploy_test.cc)
target_compile_definitions(gestyle_deploy_test PRIVATE
  GESTYLE_SERVER_BIN="$<TARGET_FILE:gestyle-server>"
  GESTYLE_YAML_PYTHON="${GESTYLE_YAML_PYTHON}")
target_link_libraries(gestyle_deploy_test PRIVATE gestyle_testing
  gestyle_testing_process nlohmann_json::nlohmann_json absl::status
  absl::statusor absl::strings GTest::gtest_main GTest::gmock)
add_dependencies(gestyle_deploy_test gestyle-server)
# One LABELS pair per label: gtest_discover_tests (CMake 3.25) flattens
# PROPERTIES into one list, so LABELS "deploy;integration" came out as
# LABELS deploy, integration TIMEOUT, 60: no `integration` label and no
# timeout. ctest adds a repeated LABELS to the test's labels.
gtest_discover_tests(gestyle_deploy_test DISCOVERY_TIMEOUT 120
                     PROPERTIES LABELS deploy LABELS integration TIMEOUT 60)
