voxcap_add_library(NAME voxcap_label
  SRCS components.cc labeler.cc labeler_state.cc
  DEPS voxcap_geometry voxcap_carve Eigen3::Eigen)
target_compile_options(voxcap_label PRIVATE -O3)
voxcap_add_test(NAME label_test SRCS label_test.cc DEPS voxcap_label voxcap_sim)
