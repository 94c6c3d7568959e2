# core: pure C++ (Eigen + Abseil; nlohmann_json, header-only, for custom rig
# profiles). No gRPC, protobuf or libtorch here.
find_package(nlohmann_json 3 REQUIRED)
add_library(gestyle_core
  src/atomic_file.cc
  src/memory.cc
  src/motion/bvh.cc
  src/motion/bvh_writer.cc
  src/motion/dataset_names.cc
  src/motion/kinematics.cc
  src/motion/motion.cc
  src/motion/pose_distance.cc
  src/motion/reference_skeleton.cc
  src/motion/representation.cc
  src/motion/resample.cc
  src/motion/rig.cc
  src/motion/rig_automap.cc
  src/motion/rig_automap_score.cc
  src/motion/rig_fit.cc
  src/motion/rig_names.cc
  src/motion/rig_options.cc
  src/motion/rig_profiles.cc
  src/motion/rotation.cc
  src/motion/skeleton.cc
  src/model/autoencoder.cc
  src/model/kernels.cc
  src/model/kernels_avx512.cc
  src/model/layers.cc
  src/model/model.cc
  src/model/style_code.cc
  src/model/safetensors.cc
  src/model/streaming.cc
  src/model/tokens.cc
  src/model/transformer.cc
  src/stylize/anchor.cc
  src/stylize/foot_lock.cc
  src/stylize/latency.cc
  src/stylize/pipeline.cc
  src/stylize/rig_stage.cc
  src/stylize/stream_session.cc
  src/stylize/stream_state.cc
  src/stylize/style.cc
  src/stylize/transfer.cc
  src/text.cc
)
# The one file with AVX-512 code (kernels.h: chosen at run time, the build's
# baseline stays GESTYLE_ARCH_FLAGS).
set_source_files_properties(src/model/kernels_avx512.cc PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq")
target_include_directories(gestyle_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gestyle_core PUBLIC
  Eigen3::Eigen
  absl::function_ref absl::status absl::statusor absl::flat_hash_map absl::flat_hash_set absl::strings absl::str_format absl::span
)
target_link_libraries(gestyle_core PRIVATE nlohmann_json::nlohmann_json)
