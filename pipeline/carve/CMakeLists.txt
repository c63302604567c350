voxcap_add_library(NAME voxcap_carve
  SRCS carver.cc
  DEPS voxcap_geometry voxcap_segment TBB::tbb)
target_compile_options(voxcap_carve PRIVATE -O3)
voxcap_add_test(NAME carve_test SRCS carve_test.cc DEPS voxcap_carve voxcap_sim)
