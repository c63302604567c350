voxcap_add_library(NAME voxcap_segment
  SRCS bitmask.cc morphology.cc colour_kernels.cc segmenter.cc
  DEPS voxcap_core opencv_core TBB::tbb
  PRIVATE_DEPS opencv_imgproc opencv_video)
voxcap_add_test(NAME segment_test SRCS segment_test.cc DEPS voxcap_segment voxcap_sim)
# gcc's -O2 vectorises only loops that need no epilogue; the per-pixel loops
# here need the full vectoriser (4-8 pixels per instruction).
target_compile_options(voxcap_segment PRIVATE -O3 -ffp-contract=off)
