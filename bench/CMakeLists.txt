# Scoring of labels against studio truth: shared by voxcap-eval and the tests.
voxcap_add_library(NAME voxcap_label_score SRCS label_score.cc
  DEPS voxcap_label voxcap_sim nlohmann_json::nlohmann_json)
voxcap_add_executable(NAME voxcap-eval SRCS eval_main.cc
  DEPS voxcap_sim voxcap_segment voxcap_carve voxcap_label voxcap_label_score voxcap_pose_score voxcap_keypoint_score
       CLI11::CLI11
       nlohmann_json::nlohmann_json opencv_imgcodecs)
voxcap_add_executable(NAME studio_bench SRCS studio_bench.cc DEPS voxcap_sim benchmark::benchmark)
# The evaluation harness is itself tested: a short scene must give a sane report.
add_test(NAME eval_smoke COMMAND voxcap-eval --scene ${PROJECT_SOURCE_DIR}/scenes/two_people.yaml
         --frames 4 --json --report ${CMAKE_CURRENT_BINARY_DIR}/eval_smoke.json)
set_tests_properties(eval_smoke PROPERTIES PASS_REGULAR_EXPRESSION "\"joints_on_own_silhouette_fraction\": 0\\.[89]")
# The clothing x room benchmark's tool on two cells: it runs, and a person
# the segmentation loses is reported as a miss (null), never as 0 mm.
add_test(NAME clothing_rooms_smoke
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/clothing_rooms.py --build ${PROJECT_BINARY_DIR}
          --frames 8 --each-garment-once --check
          --json ${CMAKE_CURRENT_BINARY_DIR}/clothing_rooms_smoke.json)
set_tests_properties(clothing_rooms_smoke PROPERTIES TIMEOUT 300)
# The skeleton generalization benchmark's tool on two clips of two families,
# two folds, the 4-camera ring, 15 frames, the small 8-clip pool (cheap to
# build twice): it runs, misses are null, and no
# fold's codebook holds the actor and motion it evaluates.
add_test(NAME pose_generalization_smoke
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/pose_generalization.py --build ${PROJECT_BINARY_DIR}
          --clips 131_01,bandai1_punch --rigs ring4 --takes "" --frames 15 --folds 2 --pool small --check
          --json ${CMAKE_CURRENT_BINARY_DIR}/pose_generalization_smoke.json)
set_tests_properties(pose_generalization_smoke PROPERTIES TIMEOUT 300)
voxcap_add_executable(NAME segment_bench SRCS segment_bench.cc
  DEPS voxcap_segment voxcap_sim benchmark::benchmark)
voxcap_add_executable(NAME carve_bench SRCS carve_bench.cc
  DEPS voxcap_pipeline voxcap_carve voxcap_segment voxcap_sim benchmark::benchmark)
voxcap_add_executable(NAME label_bench SRCS label_bench.cc
  DEPS voxcap_label voxcap_carve voxcap_sim benchmark::benchmark TBB::tbb)
voxcap_add_executable(NAME storage_bench SRCS storage_bench.cc
  DEPS voxcap_storage benchmark::benchmark)
# Scoring of skeletons against studio truth, and the scene runner behind the
# pose accuracy tests and voxcap-eval.
voxcap_add_library(NAME voxcap_pose_score SRCS pose_score.cc
  DEPS voxcap_pipeline voxcap_sim nlohmann_json::nlohmann_json TBB::tbb opencv_imgproc opencv_imgcodecs)
voxcap_add_executable(NAME pose_eval SRCS pose_eval_main.cc
  DEPS voxcap_pose_score voxcap_sim CLI11::CLI11 nlohmann_json::nlohmann_json)
voxcap_add_executable(NAME pose_bench SRCS pose_bench.cc
  DEPS voxcap_pose_score voxcap_sim benchmark::benchmark TBB::tbb)
# End to end: the server binary and the client over loopback gRPC.
voxcap_add_executable(NAME server_bench SRCS server_bench.cc
  DEPS voxcap_client voxcap_test_recording voxcap_codec CLI11::CLI11 nlohmann_json::nlohmann_json Boost::headers)
target_compile_definitions(server_bench PRIVATE VOXCAP_SERVER_BINARY="$<TARGET_FILE:voxcap-server>")
add_dependencies(server_bench voxcap-server default_codebook)
voxcap_add_executable(NAME keypoints_bench SRCS keypoints_bench.cc
  DEPS voxcap_keypoints benchmark::benchmark)
# The keypoint path on studio scenes with synthetic detections (issue 16).
voxcap_add_library(NAME voxcap_keypoint_score SRCS keypoint_score.cc
  DEPS voxcap_pose_score voxcap_pipeline voxcap_sim nlohmann_json::nlohmann_json)
voxcap_add_executable(NAME keypoint_eval SRCS keypoint_eval_main.cc
  DEPS voxcap_keypoint_score CLI11::CLI11 nlohmann_json::nlohmann_json)
