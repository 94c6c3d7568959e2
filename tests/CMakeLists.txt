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

# One test binary per area keeps link time low on a 2-core machine.
function(gestyle_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gestyle_core gestyle_testing
                        GTest::gtest_main GTest::gmock)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS core)
endfunction()

gestyle_test(motion_test
  core/motion/bvh_test.cc
  core/motion/kinematics_test.cc
  core/motion/representation_test.cc
  core/motion/resample_test.cc
  core/motion/rotation_test.cc
  core/motion/skeleton_test.cc
)

if(GESTYLE_FUZZ)
  add_subdirectory(fuzz)
endif()
