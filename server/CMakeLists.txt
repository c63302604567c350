voxcap_add_library(NAME voxcap_server
  SRCS convert.cc metrics.cc session.cc session_manager.cc grpc_service.cc server.cc
  DEPS voxcap_pipeline voxcap_codec voxcap_storage voxcap_proto TBB::tbb gRPC::grpc++
  PRIVATE_DEPS gRPC::grpc++_reflection nlohmann_json::nlohmann_json)
voxcap_add_executable(NAME voxcap-server SRCS main.cc DEPS voxcap_server CLI11::CLI11)
target_compile_definitions(voxcap-server PRIVATE
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb")
add_dependencies(voxcap-server default_codebook)
