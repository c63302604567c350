# The core every module shares: Status, hostile-input text helpers, byte
# snapshots, the joint set. Depends on nothing of the project.
voxcap_add_library(NAME voxcap_core SRCS status.cc text.cc joints.cc stats.cc)
voxcap_add_test(NAME status_test SRCS status_test.cc DEPS voxcap_core)
voxcap_add_test(NAME text_test SRCS text_test.cc DEPS voxcap_core nlohmann_json::nlohmann_json)
voxcap_add_test(NAME joints_test SRCS joints_test.cc DEPS voxcap_core)
voxcap_add_test(NAME stats_test SRCS stats_test.cc DEPS voxcap_core)
