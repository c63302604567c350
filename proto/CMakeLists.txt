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
