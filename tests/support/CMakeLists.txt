# What the tests and the service benchmark share and the product must not
# ship: a studio scene rendered into the JPEG frame sets a client would send.
voxcap_add_library(NAME voxcap_test_recording
  SRCS studio_recording.cc
  DEPS voxcap_proto voxcap_sim voxcap_codec TBB::tbb)
