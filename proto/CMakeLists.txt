find_package(Protobuf REQUIRED)

add_library(kinespec_proto kinespec.proto)
add_library(kinespec::proto ALIAS kinespec_proto)
protobuf_generate(TARGET kinespec_proto LANGUAGE cpp)
target_include_directories(kinespec_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(kinespec_proto PUBLIC protobuf::libprotobuf)
# generated code is not ours to warn about
target_compile_options(kinespec_proto PRIVATE -w)

# Python modules for clients (tools/python_subscriber.py): build/python/kinespec_pb2.py
set(KINESPEC_PY_OUT ${CMAKE_BINARY_DIR}/python)
file(MAKE_DIRECTORY ${KINESPEC_PY_OUT})
add_custom_command(
  OUTPUT ${KINESPEC_PY_OUT}/kinespec_pb2.py
  COMMAND protobuf::protoc --python_out=${KINESPEC_PY_OUT} -I ${CMAKE_CURRENT_SOURCE_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/kinespec.proto
  DEPENDS kinespec.proto
  COMMENT "Generating Python protobuf module")
add_custom_target(kinespec_proto_python ALL DEPENDS ${KINESPEC_PY_OUT}/kinespec_pb2.py)
