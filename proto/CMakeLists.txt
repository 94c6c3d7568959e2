# The public API as one library that server and client link (core never does).
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(GESTYLE_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/gestyle/v1/gestyle.proto)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(GEN_SRCS
  ${GEN_DIR}/gestyle/v1/gestyle.pb.cc
  ${GEN_DIR}/gestyle/v1/gestyle.grpc.pb.cc)
set(GEN_HDRS
  ${GEN_DIR}/gestyle/v1/gestyle.pb.h
  ${GEN_DIR}/gestyle/v1/gestyle.grpc.pb.h)
add_custom_command(
  OUTPUT ${GEN_SRCS} ${GEN_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN_DIR}
    --grpc_out=${GEN_DIR}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${GESTYLE_PROTO}
  DEPENDS ${GESTYLE_PROTO}
  COMMENT "Generating C++ from gestyle/v1/gestyle.proto")

add_library(gestyle_proto ${GEN_SRCS})
target_include_directories(gestyle_proto SYSTEM PUBLIC ${GEN_DIR})
target_link_libraries(gestyle_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated code is not ours to keep warning-free.
target_compile_options(gestyle_proto PRIVATE -w)

# Conversions between these messages and core types, shared by server and
# client.
add_subdirectory(wire)
