# The `gestyle` command-line tool over core (no gRPC here: the service
# client is client/gestyle-client).
find_package(nlohmann_json 3 REQUIRED)
add_executable(gestyle
  common.cc
  eval_commands.cc
  eval_common.cc
  eval_plots.cc
  eval_report_json.cc
  eval_report_markdown.cc
  main.cc
  metrics_command.cc
  motion_commands.cc
  stylize_commands.cc
  view_commands.cc
)
# Where `gestyle view` finds the built viewer page (viewer/CMakeLists.txt).
target_compile_definitions(gestyle PRIVATE
  GESTYLE_DEFAULT_MODEL="${GESTYLE_DEFAULT_MODEL}"
  GESTYLE_VIEWER_BUILD_DIR="${CMAKE_BINARY_DIR}/viewer"
  GESTYLE_VIEWER_INSTALL_DIR="${CMAKE_INSTALL_PREFIX}/share/gestyle/viewer")
target_link_libraries(gestyle PRIVATE gestyle_core gestyle_eval gestyle_options gestyle_progress
                      nlohmann_json::nlohmann_json
                      absl::strings absl::str_format)
install(TARGETS gestyle)
