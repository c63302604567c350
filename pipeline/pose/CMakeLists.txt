voxcap_add_library(NAME voxcap_pose
  SRCS feature.cc ann.cc codebook.cc decoder.cc distance_field.cc silhouette.cc refine.cc keypoint_rays.cc estimator.cc
  DEPS voxcap_core voxcap_geometry voxcap_label voxcap_keypoints Eigen3::Eigen TBB::tbb
  PRIVATE_DEPS Ceres::ceres)
target_compile_options(voxcap_pose PRIVATE -O3)
voxcap_add_test(NAME pose_test SRCS pose_test.cc DEPS voxcap_pose)
if(VOXCAP_SANITIZE)
  # hnswlib 0.6.2's graph search prefetches one neighbour id past the end of
  # a node's link list (a 4-byte read inside malloc's slack; upstream
  # nmslib/hnswlib#578). AddressSanitizer stops on it, so the one file that
  # includes hnswlib is built without ASan (UBSan stays on).
  set_source_files_properties(ann.cc PROPERTIES COMPILE_OPTIONS "-fno-sanitize=address")
endif()
