# gestyle-client: the service's command-line client (stylize a clip through
# a stream, manage styles, model info, load test), plus a Python client.
find_package(nlohmann_json 3 REQUIRED)

add_library(gestyle_client_lib
  endpoints.cc
  flags.cc
  latency.cc
  load.cc
  resume.cc
  rpc.cc
  style_library.cc
  wire.cc
)
target_include_directories(gestyle_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gestyle_client_lib PUBLIC
  gestyle_core gestyle_proto gestyle_wire absl::status absl::statusor
  absl::strings absl::str_format absl::span absl::function_ref)

add_executable(gestyle-client
  load_command.cc
  main.cc
  styles_command.cc
  stylize_command.cc
)
target_compile_definitions(gestyle-client PRIVATE
  GESTYLE_DEFAULT_CLIP="${GESTYLE_BUNDLED_DIR}/bandai-namco-1/content/dataset-1_bye_normal_001.bvh")
target_link_libraries(gestyle-client PRIVATE gestyle_client_lib
  nlohmann_json::nlohmann_json)
install(TARGETS gestyle-client)

# Python client: gestyle_client.py, the examples and stubs generated from
# the proto, all in ${CMAKE_CURRENT_BINARY_DIR}/python. Debian's python3-grpcio
# and python3-protobuf live under /usr/bin/python3 (a pyenv or venv python3
# on PATH may lack them), so that interpreter is tried first.
set(GESTYLE_PYTHON "" CACHE FILEPATH
    "Python 3 with grpcio and protobuf for the Python client (empty: detect)")
if(NOT GESTYLE_PYTHON)
  foreach(candidate /usr/bin/python3 python3)
    find_program(_gestyle_py NAMES ${candidate} NO_CACHE)
    if(_gestyle_py)
      execute_process(COMMAND ${_gestyle_py} -c "import grpc, google.protobuf"
                      RESULT_VARIABLE _gestyle_py_rc OUTPUT_QUIET ERROR_QUIET)
      if(_gestyle_py_rc EQUAL 0)
        set(GESTYLE_PYTHON ${_gestyle_py} CACHE FILEPATH
            "Python 3 with grpcio and protobuf for the Python client" FORCE)
        break()
      endif()
    endif()
    unset(_gestyle_py)
  endforeach()
endif()

set(GESTYLE_PYTHON_CLIENT_DIR ${CMAKE_CURRENT_BINARY_DIR}/python CACHE INTERNAL
    "Where the Python client and its stubs are built")
if(GESTYLE_PYTHON)
  set(py_out ${GESTYLE_PYTHON_CLIENT_DIR})
  get_filename_component(py_proto_root ${CMAKE_CURRENT_SOURCE_DIR}/../proto
                         ABSOLUTE)
  set(py_proto ${py_proto_root}/gestyle/v1/gestyle.proto)
  set(py_stubs ${py_out}/gestyle/v1/gestyle_pb2.py
               ${py_out}/gestyle/v1/gestyle_pb2_grpc.py)
  execute_process(COMMAND ${GESTYLE_PYTHON} -c "import grpc_tools.protoc"
                  RESULT_VARIABLE _gestyle_grpc_tools OUTPUT_QUIET ERROR_QUIET)
  if(_gestyle_grpc_tools EQUAL 0)
    set(py_protoc ${GESTYLE_PYTHON} -m grpc_tools.protoc
        --grpc_python_out=${py_out})
  else()
    find_program(GESTYLE_PROTOC protoc REQUIRED)
    find_program(GESTYLE_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
    set(py_protoc ${GESTYLE_PROTOC}
        --plugin=protoc-gen-grpc_python=${GESTYLE_GRPC_PYTHON_PLUGIN}
        --grpc_python_out=${py_out})
  endif()
  add_custom_command(
    OUTPUT ${py_stubs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${py_out}
    COMMAND ${py_protoc} --proto_path=${py_proto_root}
            --python_out=${py_out} ${py_proto}
    DEPENDS ${py_proto}
    COMMENT "Generating Python stubs from gestyle/v1/gestyle.proto")
  set(py_copies)
  foreach(f gestyle_client.py gestyle_bvh.py example_stream.py)
    add_custom_command(
      OUTPUT ${py_out}/${f}
      COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/python/${f}
              ${py_out}/${f}
      DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/${f})
    list(APPEND py_copies ${py_out}/${f})
  endforeach()
  add_custom_target(gestyle_python_client ALL DEPENDS ${py_stubs} ${py_copies})
  message(STATUS "Python client: ${GESTYLE_PYTHON} -> ${py_out}")
else()
  message(STATUS "Python client not built: no python3 that imports grpc and "
                 "google.protobuf (apt-get install python3-grpcio "
                 "python3-protobuf, or set GESTYLE_PYTHON)")
endif()
