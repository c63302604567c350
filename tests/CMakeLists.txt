add_subdirectory(support)
# Integration tests on real recordings (no ground truth: consistency checks).
voxcap_add_test(NAME real_data_test SRCS real_data_test.cc
  DEPS voxcap_carve voxcap_segment voxcap_sim voxcap_pipeline voxcap_pose_score tinyxml2::tinyxml2
       opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json)
target_compile_definitions(real_data_test PRIVATE
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb")
add_dependencies(real_data_test default_codebook)
# Labeling accuracy through the whole front end on studio scenes.
voxcap_add_test(NAME label_accuracy_test SRCS label_accuracy_test.cc
  DEPS voxcap_label_score voxcap_label voxcap_carve voxcap_segment voxcap_sim TBB::tbb)
# A session checkpoint through carving, labeling and skeletons.
voxcap_add_test(NAME checkpoint_test SRCS checkpoint_test.cc DEPS voxcap_pipeline voxcap_sim TBB::tbb)
target_compile_definitions(checkpoint_test PRIVATE
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb")
add_dependencies(checkpoint_test default_codebook)
# The codebook builder and the articulated refinement on studio bodies.
voxcap_add_test(NAME pose_model_test SRCS pose_model_test.cc DEPS voxcap_pose voxcap_sim)
# Skeleton accuracy through the whole pipeline on studio scenes.
voxcap_add_test(NAME pose_accuracy_test SRCS pose_accuracy_test.cc DEPS voxcap_pose_score voxcap_sim)
# The keypoint path on studio scenes with the synthetic detector's faults.
voxcap_add_test(NAME keypoint_accuracy_test SRCS keypoint_accuracy_test.cc DEPS voxcap_keypoint_score)
target_compile_definitions(keypoint_accuracy_test PRIVATE VOXCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The service end to end: the real server binary, gRPC, a real SQLite file.
voxcap_add_test(NAME server_test SRCS server_test.cc
  DEPS voxcap_client voxcap_test_recording voxcap_pipeline voxcap_codec voxcap_sim SQLite::SQLite3 TBB::tbb opencv_imgcodecs
       nlohmann_json::nlohmann_json
       opencv_imgproc)
target_compile_definitions(server_test PRIVATE
  VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>"
  VOXCAP_CLIENT_BINARY="$<TARGET_FILE:voxcap>"
  VOXCAP_STUDIO_BINARY="$<TARGET_FILE:voxcap-studio>"
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb")
add_dependencies(server_test voxcap-server voxcap voxcap-studio default_codebook)
set_tests_properties(server_test PROPERTIES LABELS server TIMEOUT 900)
if(VOXCAP_SANITIZE OR VOXCAP_TSAN)
  set_tests_properties(server_test PROPERTIES TIMEOUT 3600)  # every frame is several times slower
endif()
# The second, independent client: Python with Debian's python3-grpcio.
add_test(NAME python_client_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py --build ${PROJECT_BINARY_DIR})
set_tests_properties(python_client_test PROPERTIES TIMEOUT 600)
# The live page in Debian's Chromium (playwright-core from web/node_modules).
add_test(NAME web_live_page_test
  COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/web/live_page_test.mjs --build ${PROJECT_BINARY_DIR})
set_tests_properties(web_live_page_test PROPERTIES TIMEOUT 300)
# The HTTP front end: REST mirror, live WebSocket, statuses (Beast client).
voxcap_add_test(NAME http_test SRCS http_test.cc
  DEPS voxcap_client voxcap_test_recording Boost::headers nlohmann_json::nlohmann_json)
target_compile_definitions(http_test PRIVATE
  VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>"
  VOXCAP_DEFAULT_CODEBOOK="${PROJECT_BINARY_DIR}/codebook/default.vxcb")
add_dependencies(http_test voxcap-server default_codebook)
set_tests_properties(http_test PROPERTIES LABELS server TIMEOUT 600)
# Exports (BVH, TRC, CSV, JSON lines) against the studio's true joints.
voxcap_add_test(NAME export_test SRCS export_test.cc DEPS voxcap_storage voxcap_sim)
# The hostile-client suite: raw HTTP bytes, WebSocket upgrades and hand-made
# gRPC messages against the real server binary (docs/security.md).
voxcap_add_test(NAME hostile_test SRCS hostile_test.cc
  DEPS voxcap_proto voxcap_geometry voxcap_codec nlohmann_json::nlohmann_json)
target_compile_definitions(hostile_test PRIVATE VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>")
add_dependencies(hostile_test voxcap-server)
set_tests_properties(hostile_test PROPERTIES LABELS server TIMEOUT 300)
if(VOXCAP_FUZZ)
  add_subdirectory(fuzz)
endif()
# Storage faults against the real server: disk full then freed (tmpfs),
# read-only, deleted, locked, unwritable -shm; the database file is the truth.
voxcap_add_test(NAME storage_fault_test SRCS storage_fault_test.cc
  DEPS voxcap_proto voxcap_codec SQLite::SQLite3)
target_compile_definitions(storage_fault_test PRIVATE VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>")
add_dependencies(storage_fault_test voxcap-server)
set_tests_properties(storage_fault_test PROPERTIES LABELS server TIMEOUT 300)
# The memory estimate the server's budget charges a session, against real
# resident growth on rigs of several sizes.
voxcap_add_test(NAME pipeline_memory_test SRCS pipeline_memory_test.cc DEPS voxcap_pipeline voxcap_sim)
# The memory budget against the real server: peak resident set within
# --memory-budget under sessions at the limits, uploads and body floods.
voxcap_add_test(NAME memory_budget_test SRCS memory_budget_test.cc DEPS voxcap_proto voxcap_codec)
target_compile_definitions(memory_budget_test PRIVATE VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>")
add_dependencies(memory_budget_test voxcap-server)
set_tests_properties(memory_budget_test PROPERTIES LABELS server TIMEOUT 300)
# TLS against the real server with openssl-made certificates: gRPC, HTTPS,
# WSS, mutual TLS, and no token in clear text beyond loopback.
voxcap_add_test(NAME tls_test SRCS tls_test.cc
  DEPS voxcap_proto voxcap_codec Boost::headers OpenSSL::SSL OpenSSL::Crypto)
target_compile_definitions(tls_test PRIVATE VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>")
add_dependencies(tls_test voxcap-server)
set_tests_properties(tls_test PROPERTIES LABELS server TIMEOUT 300)
# The layering: the include graph and what the CLI links (scripts/check-layers.sh).
add_test(NAME layering_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/../scripts/check-layers.sh ${PROJECT_BINARY_DIR})
set_tests_properties(layering_test PROPERTIES TIMEOUT 60)
