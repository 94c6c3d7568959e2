# gRPC adapter over core: service, style-bank cache, stream reactors, main.
add_library(gestyle_server_lib
  auth.cc
  bank_store.cc
  echo_session.cc
  log.cc
  memory_trim.cc
  metrics.cc
  model_info.cc
  output_queue.cc
  reactor_session.cc
  register_reactor.cc
  service.cc
  status.cc
  style_id.cc
  style_registry.cc
  stylize_reactor.cc
  worker_pool.cc
)
target_include_directories(gestyle_server_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# gestyle_build_info reports the version --version prints (common/).
add_dependencies(gestyle_server_lib gestyle_version)
target_include_directories(gestyle_server_lib PRIVATE
  ${CMAKE_BINARY_DIR}/common/generated)
find_package(prometheus-cpp REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 style ids
target_link_libraries(gestyle_server_lib PUBLIC
  gestyle_core gestyle_proto gestyle_wire prometheus-cpp::pull OpenSSL::Crypto
  absl::synchronization absl::time absl::any_invocable absl::flat_hash_set)

add_executable(gestyle-server main.cc)
target_compile_definitions(gestyle-server PRIVATE
  GESTYLE_DEFAULT_MODEL="${GESTYLE_DEFAULT_MODEL}"
  GESTYLE_DEFAULT_REALTIME_MODEL="${GESTYLE_DEFAULT_REALTIME_MODEL}"
  GESTYLE_DEFAULT_STYLES="${GESTYLE_BUNDLED_DIR}/bandai-namco-1/styles")
target_link_libraries(gestyle-server PRIVATE gestyle_server_lib
  gRPC::grpc++_reflection gestyle_options)
install(TARGETS gestyle-server)
