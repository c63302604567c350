# The OpenAPI document is compiled in, so /openapi.json needs no files.
set(VOXCAP_OPENAPI_FILE ${PROJECT_SOURCE_DIR}/proto/openapi.json)
file(READ ${VOXCAP_OPENAPI_FILE} VOXCAP_OPENAPI_JSON)
configure_file(openapi.cc.in ${CMAKE_CURRENT_BINARY_DIR}/openapi.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${VOXCAP_OPENAPI_FILE})

voxcap_add_library(NAME voxcap_server
  SRCS convert.cc memory_budget.cc metrics.cc result_queue.cc session.cc session_manager.cc grpc_service.cc grpc_streams.cc grpc_calls.cc http_message.cc http_api.cc log.cc http_server.cc server.cc
       ${CMAKE_CURRENT_BINARY_DIR}/openapi.cc
  DEPS voxcap_pipeline voxcap_codec voxcap_storage voxcap_proto TBB::tbb gRPC::grpc++
  PRIVATE_DEPS gRPC::grpc++_reflection nlohmann_json::nlohmann_json Boost::headers spdlog::spdlog OpenSSL::SSL
    OpenSSL::Crypto)
voxcap_add_executable(NAME voxcap-server SRCS main.cc DEPS voxcap_server CLI11::CLI11)
target_compile_definitions(voxcap-server PRIVATE
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb"
  VOXCAP_DEFAULT_WEB_ROOT="${PROJECT_SOURCE_DIR}/web")
add_dependencies(voxcap-server default_codebook)
if(VOXCAP_SANITIZE)
  # oneTBB 2021.8's graph_task::destruct_and_deallocate casts `this` to the
  # derived task type after running its destructor (flow-graph header code,
  # inlined here); UBSan's vptr check stops on that cast. Only that check is
  # off, for the one file that instantiates the flow graph.
  set_source_files_properties(session.cc PROPERTIES COMPILE_OPTIONS "-fno-sanitize=vptr")
endif()
voxcap_add_test(NAME session_test SRCS session_test.cc DEPS voxcap_server)
voxcap_add_test(NAME result_queue_test SRCS result_queue_test.cc DEPS voxcap_server)
voxcap_add_test(NAME http_message_test SRCS http_message_test.cc DEPS voxcap_server Boost::headers nlohmann_json::nlohmann_json)
voxcap_add_test(NAME http_api_test SRCS http_api_test.cc DEPS voxcap_server Boost::headers nlohmann_json::nlohmann_json)
voxcap_add_test(NAME log_test SRCS log_test.cc DEPS voxcap_server)
