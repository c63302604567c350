voxcap_add_library(NAME voxcap_sim
  SRCS bvh.cc mocap.cc body.cc scene.cc studio.cc
  DEPS voxcap_geometry voxcap_pose opencv_core TBB::tbb
  PRIVATE_DEPS yaml-cpp)
target_compile_definitions(voxcap_sim PRIVATE VOXCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
voxcap_add_test(NAME bvh_test SRCS bvh_test.cc DEPS voxcap_sim)
