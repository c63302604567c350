# Reading real recordings: dataset directories, video manifests, voxel truth
# files; whole-file helpers. Used by the client, the studio and the tests.
voxcap_add_library(NAME voxcap_io
  SRCS files.cc dataset.cc
  DEPS voxcap_core voxcap_geometry Eigen3::Eigen opencv_core
  PRIVATE_DEPS voxcap_codec yaml-cpp nlohmann_json::nlohmann_json opencv_imgcodecs opencv_videoio)
