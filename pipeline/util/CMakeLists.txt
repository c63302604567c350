voxcap_add_library(NAME voxcap_util SRCS status.cc text.cc)
voxcap_add_test(NAME status_test SRCS status_test.cc DEPS voxcap_util)
voxcap_add_test(NAME text_test SRCS text_test.cc DEPS voxcap_util nlohmann_json::nlohmann_json)
