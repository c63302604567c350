voxcap_add_library(NAME voxcap_storage
  SRCS sqlite_store.cc
  DEPS voxcap_util SQLite::SQLite3 Threads::Threads)
voxcap_add_test(NAME storage_test SRCS storage_test.cc DEPS voxcap_storage)
