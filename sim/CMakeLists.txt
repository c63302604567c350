voxcap_add_library(NAME voxcap_sim
  SRCS bvh.cc mocap.cc body.cc scene.cc studio.cc jpeg.cc dataset.cc codebook_builder.cc
  DEPS voxcap_geometry voxcap_pose opencv_core TBB::tbb
  PRIVATE_DEPS yaml-cpp nlohmann_json::nlohmann_json PkgConfig::TURBOJPEG opencv_imgcodecs opencv_videoio
    opencv_imgproc)
target_compile_definitions(voxcap_sim PRIVATE VOXCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
voxcap_add_test(NAME bvh_test SRCS bvh_test.cc DEPS voxcap_sim)
voxcap_add_test(NAME studio_test SRCS studio_test.cc DEPS voxcap_sim)
voxcap_add_executable(NAME voxcap-studio SRCS studio_main.cc DEPS voxcap_sim CLI11::CLI11)
voxcap_add_test(NAME dataset_test SRCS dataset_test.cc DEPS voxcap_sim)
voxcap_add_executable(NAME voxcap-codebook SRCS codebook_main.cc DEPS voxcap_sim CLI11::CLI11)
