voxcap_add_library(NAME voxcap_segment
  SRCS bitmask.cc segmenter.cc
  DEPS voxcap_util opencv_core TBB::tbb
  PRIVATE_DEPS opencv_imgproc opencv_video)
voxcap_add_test(NAME segment_test SRCS segment_test.cc DEPS voxcap_segment voxcap_sim)
