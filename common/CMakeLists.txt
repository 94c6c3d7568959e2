# Code the four binaries share that is not part of the core library (core
# stays Eigen and Abseil only, and is what the server links for the model):
# the command-line option library every binary parses its arguments with,
# and the progress bar of long work.
find_package(CLI11 2 CONFIG REQUIRED)

# The version `--version` prints: project(VERSION), the git description of
# the source tree (re-read on every build; written only when it changes, so
# an unchanged tree rebuilds nothing) and the build type.
set(gestyle_version_inc ${CMAKE_CURRENT_BINARY_DIR}/generated/gestyle_version.inc)
add_custom_target(gestyle_version
  COMMAND ${CMAKE_COMMAND}
          -DOUT=${gestyle_version_inc}
          -DSOURCE_DIR=${CMAKE_SOURCE_DIR}
          -DVERSION=${PROJECT_VERSION}
          -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/version.cmake
  BYPRODUCTS ${gestyle_version_inc}
  COMMENT "gestyle version"
  VERBATIM)

add_library(gestyle_options STATIC src/options/options.cc)
add_dependencies(gestyle_options gestyle_version)
target_include_directories(gestyle_options
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(gestyle_options
  PUBLIC absl::status absl::statusor absl::strings absl::span absl::time
  PRIVATE CLI11::CLI11 absl::str_format)

# Progress of long work (eval, training, batch stylize, streaming clients)
# on stderr: a bar with an ETA on a terminal, the --progress/--quiet pair.
add_library(gestyle_progress STATIC src/progress/progress.cc)
target_include_directories(gestyle_progress
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_progress
  PUBLIC gestyle_options absl::status absl::statusor absl::strings
  PRIVATE absl::str_format)
