voxcap_add_library(NAME voxcap_storage
  SRCS sqlite_store.cc sqlite_util.cc export.cc
  DEPS voxcap_core SQLite::SQLite3 Threads::Threads
  PRIVATE_DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
voxcap_add_test(NAME storage_test SRCS storage_test.cc DEPS voxcap_storage)
