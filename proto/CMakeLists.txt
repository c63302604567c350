# voxcap.proto -> one generated-code library, linked by server and client.
set(VOXCAP_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/voxcap.proto)
set(gen ${CMAKE_CURRENT_BINARY_DIR}/proto)
set(VOXCAP_PROTO_SRCS ${gen}/voxcap.pb.cc ${gen}/voxcap.grpc.pb.cc)
set(VOXCAP_PROTO_HDRS ${gen}/voxcap.pb.h ${gen}/voxcap.grpc.pb.h)
add_custom_command(
  OUTPUT ${VOXCAP_PROTO_SRCS} ${VOXCAP_PROTO_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${gen}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${gen} --grpc_out=${gen}
    --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
    ${VOXCAP_PROTO}
  DEPENDS ${VOXCAP_PROTO}
  COMMENT "Generating C++ code from voxcap.proto"
  VERBATIM)
add_library(voxcap_proto ${VOXCAP_PROTO_SRCS})
# Generated code: included as "proto/voxcap.pb.h"; its warnings are not ours.
target_include_directories(voxcap_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_compile_options(voxcap_proto PRIVATE -w)
target_link_libraries(voxcap_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# Python stubs for the second, independent client in the tests
# (tests/python_client_test.py, with Debian's python3-grpcio).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(VOXCAP_PYTHON_STUBS ${CMAKE_CURRENT_BINARY_DIR}/python)
add_custom_command(
  OUTPUT ${VOXCAP_PYTHON_STUBS}/voxcap_pb2.py ${VOXCAP_PYTHON_STUBS}/voxcap_pb2_grpc.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${VOXCAP_PYTHON_STUBS}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --python_out=${VOXCAP_PYTHON_STUBS} --grpc_python_out=${VOXCAP_PYTHON_STUBS}
    --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
    ${VOXCAP_PROTO}
  DEPENDS ${VOXCAP_PROTO}
  COMMENT "Generating Python stubs from voxcap.proto"
  VERBATIM)
add_custom_target(voxcap_python_stubs ALL
  DEPENDS ${VOXCAP_PYTHON_STUBS}/voxcap_pb2.py ${VOXCAP_PYTHON_STUBS}/voxcap_pb2_grpc.py)
set(VOXCAP_PYTHON_STUBS ${VOXCAP_PYTHON_STUBS} PARENT_SCOPE)
