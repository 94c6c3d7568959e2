# gestyle_wire: the one conversion between the wire (gestyle_proto) and core
# types that server and client share: field ranges, joint order, pose
# packing, and a stream's config and ready messages. Core never links it.
add_library(gestyle_wire
  src/fields.cc
  src/joints.cc
  src/poses.cc
  src/stream.cc
)
target_include_directories(gestyle_wire PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_wire PUBLIC
  gestyle_core gestyle_proto absl::status absl::statusor absl::strings
  absl::span)
