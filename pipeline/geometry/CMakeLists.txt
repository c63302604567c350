voxcap_add_library(NAME voxcap_geometry
  SRCS camera.cc volume.cc rig.cc triangulate.cc
  DEPS voxcap_core Eigen3::Eigen opencv_core
  PRIVATE_DEPS opencv_calib3d tinyxml2::tinyxml2 yaml-cpp nlohmann_json::nlohmann_json)
voxcap_add_test(NAME camera_test SRCS camera_test.cc DEPS voxcap_geometry opencv_calib3d)
voxcap_add_test(NAME volume_test SRCS volume_test.cc DEPS voxcap_geometry)
voxcap_add_test(NAME rig_test SRCS rig_test.cc DEPS voxcap_geometry opencv_calib3d)
voxcap_add_test(NAME triangulate_test SRCS triangulate_test.cc DEPS voxcap_geometry)
