# gestyle_wire: the one conversion between the wire (gestyle_proto) and core
# types that server and client share: field ranges, joint order, pose
# packing, a stream's config and ready messages, a StylizeClip request's
# settings, and the request field a refusal names. Core never links it.
add_library(gestyle_wire
  src/clip.cc
  src/field_error.cc
  src/fields.cc
  src/joints.cc
  src/poses.cc
  src/stream.cc
)
target_include_directories(gestyle_wire PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_wire PUBLIC
  gestyle_core gestyle_proto absl::status absl::statusor absl::cord absl::strings
  absl::span)
