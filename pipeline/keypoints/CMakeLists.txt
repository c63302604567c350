voxcap_add_library(NAME voxcap_keypoints
  SRCS associate.cc
  DEPS voxcap_core voxcap_geometry Eigen3::Eigen)
voxcap_add_test(NAME keypoints_test SRCS keypoints_test.cc DEPS voxcap_keypoints)
