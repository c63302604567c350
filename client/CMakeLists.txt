voxcap_add_library(NAME voxcap_client
  SRCS client.cc dataset_source.cc
  DEPS voxcap_proto voxcap_sim voxcap_util gRPC::grpc++)
voxcap_add_executable(NAME voxcap SRCS main.cc DEPS voxcap_client CLI11::CLI11)
