add_subdirectory(codec)
add_subdirectory(geometry)
add_subdirectory(segment)
add_subdirectory(carve)
add_subdirectory(label)
add_subdirectory(pose)
add_subdirectory(keypoints)
voxcap_add_library(NAME voxcap_pipeline SRCS pipeline.cc
  DEPS voxcap_segment voxcap_carve voxcap_label voxcap_pose voxcap_keypoints TBB::tbb)
