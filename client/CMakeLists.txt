# The client library and the `voxcap` CLI: gRPC, the file and dataset readers
# (io/), the codec, the rig. No simulator and no pipeline stage (the include
# graph is checked by scripts/check-layers.sh).
voxcap_add_library(NAME voxcap_client
  SRCS client.cc dataset_source.cc
  DEPS voxcap_proto voxcap_io voxcap_geometry voxcap_codec voxcap_core gRPC::grpc++)
voxcap_add_executable(NAME voxcap SRCS main.cc DEPS voxcap_client CLI11::CLI11)
voxcap_add_test(NAME client_test SRCS client_test.cc DEPS voxcap_client)
