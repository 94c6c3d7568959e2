# gestyle-client: the service's command-line client (stylize a clip through
# a stream, manage styles, model info, load test), plus a Python client.
find_package(nlohmann_json 3 REQUIRED)

add_library(gestyle_client_lib
  endpoints.cc
  ghz_report.cc
  latency.cc
  load.cc
  load_stream.cc
  server_metrics.cc
  resume.cc
  rig_flags.cc
  rpc.cc
  style_library.cc
  usage.cc
  wire.cc
)
target_include_directories(gestyle_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gestyle_client_lib PUBLIC
  gestyle_core gestyle_options gestyle_progress gestyle_proto gestyle_wire absl::status
  absl::statusor absl::strings absl::str_format absl::span absl::function_ref
  absl::time nlohmann_json::nlohmann_json)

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

# Python client: the package client/python/gestyle (pip-installable, see its
# pyproject.toml) laid out in ${CMAKE_CURRENT_BINARY_DIR}/python with its
# gRPC stubs and example_stream.py, so that the tests and examples run from
# there without an install. The stubs come from gestyle_stubs.py, as in the
# package build. Debian's python3-grpcio, python3-protobuf and
# python3-numpy live under /usr/bin/python3 (a pyenv or venv python3 on PATH
# may lack them), so that interpreter is tried first.
set(GESTYLE_PYTHON "" CACHE FILEPATH
    "Python 3 with grpcio, protobuf and numpy for the Python client (empty: detect)")
if(NOT GESTYLE_PYTHON)
  foreach(candidate /usr/bin/python3 python3)
    find_program(_gestyle_py NAMES ${candidate} NO_CACHE)
    if(_gestyle_py)
      execute_process(
        COMMAND ${_gestyle_py} -c "import grpc, google.protobuf, numpy"
        RESULT_VARIABLE _gestyle_py_rc OUTPUT_QUIET ERROR_QUIET)
      if(_gestyle_py_rc EQUAL 0)
        set(GESTYLE_PYTHON ${_gestyle_py} CACHE FILEPATH
            "Python 3 with grpcio, protobuf and numpy for the Python client"
            FORCE)
        break()
      endif()
    endif()
    unset(_gestyle_py)
  endforeach()
endif()

set(GESTYLE_PYTHON_CLIENT_DIR ${CMAKE_CURRENT_BINARY_DIR}/python CACHE INTERNAL
    "Where the Python client and its stubs are built")
if(GESTYLE_PYTHON)
  set(py_src ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set(py_out ${GESTYLE_PYTHON_CLIENT_DIR})
  get_filename_component(py_proto
    ${CMAKE_CURRENT_SOURCE_DIR}/../proto/gestyle/v1/gestyle.proto ABSOLUTE)
  set(py_stubs ${py_out}/gestyle/_proto/gestyle_pb2.py
               ${py_out}/gestyle/_proto/gestyle_pb2_grpc.py)
  add_custom_command(
    OUTPUT ${py_stubs}
    COMMAND ${GESTYLE_PYTHON} ${py_src}/gestyle_stubs.py
            ${py_out}/gestyle/_proto
    DEPENDS ${py_proto} ${py_src}/gestyle_stubs.py
    COMMENT "Generating Python stubs from gestyle/v1/gestyle.proto")
  set(py_copies)
  foreach(f example_stream.py example_playout.py gestyle/__init__.py gestyle/bvh.py
            gestyle/client.py gestyle/playout.py gestyle/resume.py
            gestyle/resume_constants.def gestyle/rpc.py gestyle/stream.py
            gestyle/_proto/__init__.py)
    add_custom_command(
      OUTPUT ${py_out}/${f}
      COMMAND ${CMAKE_COMMAND} -E copy ${py_src}/${f} ${py_out}/${f}
      DEPENDS ${py_src}/${f})
    list(APPEND py_copies ${py_out}/${f})
  endforeach()
  add_custom_target(gestyle_python_client ALL DEPENDS ${py_stubs} ${py_copies})
  message(STATUS "Python client: ${GESTYLE_PYTHON} -> ${py_out}")
else()
  message(STATUS "Python client not built: no python3 that imports grpc, "
                 "google.protobuf and numpy (apt-get install python3-grpcio "
                 "python3-protobuf python3-numpy, or set GESTYLE_PYTHON)")
endif()
