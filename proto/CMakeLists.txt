# The public API as one library that server and client link (core never does).
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(GESTYLE_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/gestyle/v1/gestyle.proto)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(GEN_SRCS
  ${GEN_DIR}/gestyle/v1/gestyle.pb.cc
  ${GEN_DIR}/gestyle/v1/gestyle.grpc.pb.cc
  ${GEN_DIR}/google/rpc/status.pb.cc
  ${GEN_DIR}/google/rpc/error_details.pb.cc)
set(GEN_HDRS
  ${GEN_DIR}/gestyle/v1/gestyle.pb.h
  ${GEN_DIR}/gestyle/v1/gestyle.grpc.pb.h
  ${GEN_DIR}/google/rpc/status.pb.h
  ${GEN_DIR}/google/rpc/error_details.pb.h)
# The rich error model's messages (google.rpc.Status and BadRequest, in the
# grpc-status-details-bin trailer): Debian ships no googleapis protos, so
# the two messages gestyle needs are written here.
set(GOOGLE_RPC_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/google/rpc/status.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/google/rpc/error_details.proto)
add_custom_command(
  OUTPUT ${GEN_SRCS} ${GEN_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN_DIR}
    --grpc_out=${GEN_DIR}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${GESTYLE_PROTO}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN_DIR}
    ${GOOGLE_RPC_PROTOS}
  DEPENDS ${GESTYLE_PROTO} ${GOOGLE_RPC_PROTOS}
  COMMENT "Generating C++ from gestyle/v1/gestyle.proto and google/rpc")

add_library(gestyle_proto ${GEN_SRCS})
target_include_directories(gestyle_proto SYSTEM PUBLIC ${GEN_DIR})
target_link_libraries(gestyle_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated code is not ours to keep warning-free.
target_compile_options(gestyle_proto PRIVATE -w)

# Conversions between these messages and core types, shared by server and
# client.
add_subdirectory(wire)
