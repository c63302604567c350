# libFuzzer targets (clang only; configure with -DVOXCAP_FUZZ=ON, which also
# turns on ASan + UBSan everywhere). scripts/fuzz.sh builds and runs them
# with the seed corpora in tests/fuzz/corpus/<name>/ (docs/security.md).
set(VOXCAP_FUZZERS)
function(voxcap_add_fuzzer NAME)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  add_executable(${NAME} ${NAME}.cc)
  target_link_libraries(${NAME} PRIVATE ${ARG_DEPS})
  target_link_options(${NAME} PRIVATE -fsanitize=fuzzer)
  set(VOXCAP_FUZZERS ${VOXCAP_FUZZERS} ${NAME} PARENT_SCOPE)
endfunction()

voxcap_add_fuzzer(rig_fuzz DEPS voxcap_geometry)
voxcap_add_fuzzer(scene_fuzz DEPS voxcap_sim)
voxcap_add_fuzzer(bvh_fuzz DEPS voxcap_sim)
voxcap_add_fuzzer(codebook_fuzz DEPS voxcap_pose)
voxcap_add_fuzzer(image_fuzz DEPS voxcap_codec)
voxcap_add_fuzzer(http_fuzz DEPS voxcap_server nlohmann_json::nlohmann_json)
voxcap_add_fuzzer(frameset_fuzz DEPS voxcap_server)
voxcap_add_fuzzer(websocket_fuzz DEPS Boost::headers Threads::Threads)
add_custom_target(fuzzers DEPENDS ${VOXCAP_FUZZERS})
