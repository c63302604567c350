voxcap_add_library(NAME voxcap_pose
  SRCS joints.cc feature.cc ann.cc codebook.cc decoder.cc refine.cc estimator.cc
  DEPS voxcap_util voxcap_label Eigen3::Eigen TBB::tbb
  PRIVATE_DEPS Ceres::ceres)
target_compile_options(voxcap_pose PRIVATE -O3)
voxcap_add_test(NAME joints_test SRCS joints_test.cc DEPS voxcap_pose)
voxcap_add_test(NAME pose_test SRCS pose_test.cc DEPS voxcap_pose)
