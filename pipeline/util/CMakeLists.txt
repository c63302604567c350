voxcap_add_library(NAME voxcap_util SRCS status.cc)
voxcap_add_test(NAME status_test SRCS status_test.cc DEPS voxcap_util)
