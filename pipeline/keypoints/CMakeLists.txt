voxcap_add_library(NAME voxcap_keypoints
  SRCS associate.cc assemble.cc skeleton.cc smooth.cc track.cc
  DEPS voxcap_core voxcap_geometry voxcap_label Eigen3::Eigen)
voxcap_add_test(NAME keypoints_test SRCS keypoints_test.cc assemble_test.cc DEPS voxcap_keypoints)
