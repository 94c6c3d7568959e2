# core: pure C++ (Eigen + Abseil). No gRPC, protobuf or libtorch here.
add_library(gestyle_core
  src/motion/bvh.cc
  src/motion/kinematics.cc
  src/motion/motion.cc
  src/motion/representation.cc
  src/motion/resample.cc
  src/motion/rotation.cc
  src/motion/skeleton.cc
)
target_include_directories(gestyle_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_core PUBLIC
  Eigen3::Eigen
  absl::status absl::statusor absl::flat_hash_map absl::flat_hash_set absl::strings absl::str_format absl::span
)
