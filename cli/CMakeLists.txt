add_executable(gestyle main.cc)
target_link_libraries(gestyle PRIVATE gestyle_core absl::flags absl::flags_parse)
