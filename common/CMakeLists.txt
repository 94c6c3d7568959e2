# Code the four binaries share that is not part of the core library (core
# stays Eigen and Abseil only, and is what the server links for the model):
# the command-line option library every binary parses its arguments with.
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
