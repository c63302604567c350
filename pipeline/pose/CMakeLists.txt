voxcap_add_library(NAME voxcap_pose SRCS joints.cc DEPS voxcap_util Eigen3::Eigen)
voxcap_add_test(NAME joints_test SRCS joints_test.cc DEPS voxcap_pose)
