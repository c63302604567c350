voxcap_add_library(NAME voxcap_client
  SRCS client.cc dataset_source.cc studio_source.cc
  DEPS voxcap_proto voxcap_sim voxcap_codec voxcap_util gRPC::grpc++ TBB::tbb)
voxcap_add_executable(NAME voxcap SRCS main.cc DEPS voxcap_client CLI11::CLI11)
