# eval: the offline evaluation (data sets, metrics, DTW, the protocols, the
# style judge, motion quality). It depends on core's runtime; nothing in
# core, the server or the clients depends on it: only the tools (`gestyle
# eval`, `gestyle metrics`), the trainer (DTW alignment of its targets), the
# tests and the bench link it.
add_library(gestyle_eval
  src/copying.cc
  src/dataset.cc
  src/dtw.cc
  src/metrics.cc
  src/pairs.cc
  src/protocol.cc
  src/quality.cc
  src/style_judge.cc
  src/tables.cc
)
target_include_directories(gestyle_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_eval PUBLIC gestyle_core)
