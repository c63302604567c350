voxcap_add_library(NAME voxcap_codec
  SRCS codec.cc
  DEPS voxcap_core opencv_core
  PRIVATE_DEPS PkgConfig::TURBOJPEG opencv_imgcodecs opencv_imgproc)
voxcap_add_test(NAME codec_test SRCS codec_test.cc DEPS voxcap_codec opencv_imgcodecs opencv_imgproc)
