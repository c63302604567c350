voxcap_add_library(NAME voxcap_sim
  SRCS bvh.cc mocap.cc body.cc scene.cc studio.cc studio_dataset.cc codebook_builder.cc detector.cc
  DEPS voxcap_geometry voxcap_pose voxcap_keypoints voxcap_codec voxcap_io opencv_core TBB::tbb
  PRIVATE_DEPS yaml-cpp nlohmann_json::nlohmann_json PkgConfig::TURBOJPEG opencv_imgcodecs opencv_videoio
    opencv_imgproc)
target_compile_definitions(voxcap_sim PRIVATE VOXCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
voxcap_add_test(NAME bvh_test SRCS bvh_test.cc DEPS voxcap_sim)
voxcap_add_test(NAME studio_test SRCS studio_test.cc DEPS voxcap_sim opencv_imgcodecs)
voxcap_add_executable(NAME voxcap-studio SRCS studio_main.cc DEPS voxcap_sim CLI11::CLI11 opencv_imgcodecs)
voxcap_add_test(NAME dataset_test SRCS dataset_test.cc DEPS voxcap_sim)
# voxcap-studio frames on the real recording: frames 0, 200 and 400 of four
# views; a step of 0 is refused with a usage error.
add_test(NAME studio_frames
  COMMAND voxcap-studio frames ${PROJECT_SOURCE_DIR}/tests/data/uu-infomcv-4cam-1person/dataset.yaml
          --every 200 --format png --out ${CMAKE_CURRENT_BINARY_DIR}/studio_frames)
set_tests_properties(studio_frames PROPERTIES PASS_REGULAR_EXPRESSION "wrote 12 images of 4 views")
add_test(NAME studio_frames_bad_step
  COMMAND voxcap-studio frames ${PROJECT_SOURCE_DIR}/tests/data/uu-infomcv-4cam-1person/dataset.yaml
          --every 0 --out ${CMAKE_CURRENT_BINARY_DIR}/studio_frames_bad)
set_tests_properties(studio_frames_bad_step PROPERTIES WILL_FAIL TRUE)
add_test(NAME studio_frames_hostile_names
  COMMAND ${CMAKE_COMMAND} -DTOOL=$<TARGET_FILE:voxcap-studio> -DSRC=${PROJECT_SOURCE_DIR}
          -DWORK=${CMAKE_CURRENT_BINARY_DIR}/studio_frames_hostile
          -P ${PROJECT_SOURCE_DIR}/cmake/frames_hostile_names_check.cmake)
voxcap_add_executable(NAME voxcap-codebook SRCS codebook_main.cc DEPS voxcap_sim CLI11::CLI11)
# Each --render value reaches the file (a solid build once came out hull).
foreach(render solid hull)
  add_test(NAME codebook_render_${render}
    COMMAND ${CMAKE_COMMAND} -DTOOL=$<TARGET_FILE:voxcap-codebook> -DRENDER=${render}
            -DCLIP=${PROJECT_SOURCE_DIR}/data/mocap/cmu/18_01.bvh
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/codebook_render_${render}.vxcb
            -P ${PROJECT_SOURCE_DIR}/cmake/codebook_render_check.cmake)
endforeach()
# The default codebook (docs/pose.md): every shipped CMU take (data/mocap/cmu
# and the 54 packed in data/mocap/cmu-more.tar.xz) at 30 poses/s, mirrored,
# near-duplicates within 20 mm merged, rendered as visual hulls at 30 mm.
# Built with the project (about a minute on 2 cores); the server and the
# demo load it from here.
file(GLOB VOXCAP_DEFAULT_CLIPS ${PROJECT_SOURCE_DIR}/data/mocap/cmu/*.bvh)
set(VOXCAP_MORE_CLIPS_DIR ${PROJECT_BINARY_DIR}/mocap/cmu-more)
set(VOXCAP_MORE_CLIPS_STAMP ${PROJECT_BINARY_DIR}/mocap/cmu-more.stamp)
add_custom_command(OUTPUT ${VOXCAP_MORE_CLIPS_STAMP}
  COMMAND ${CMAKE_COMMAND} -DARCHIVE=${PROJECT_SOURCE_DIR}/data/mocap/cmu-more.tar.xz
          -DSUMS=${PROJECT_SOURCE_DIR}/data/mocap/cmu-more.SHA256SUMS -DDEST=${VOXCAP_MORE_CLIPS_DIR}
          -DSTAMP=${VOXCAP_MORE_CLIPS_STAMP} -P ${PROJECT_SOURCE_DIR}/cmake/unpack_clips.cmake
  DEPENDS ${PROJECT_SOURCE_DIR}/data/mocap/cmu-more.tar.xz ${PROJECT_SOURCE_DIR}/data/mocap/cmu-more.SHA256SUMS
          ${PROJECT_SOURCE_DIR}/cmake/unpack_clips.cmake
  COMMENT "Unpacking the shipped CMU clips (data/mocap/cmu-more.tar.xz)"
  VERBATIM)
add_custom_target(more_clips DEPENDS ${VOXCAP_MORE_CLIPS_STAMP})
set(VOXCAP_DEFAULT_CODEBOOK ${PROJECT_BINARY_DIR}/codebook/default.vxcb)
# A sanitizer build may take the codebook a plain build made (the file does
# not depend on instrumentation; under TSan building it takes most of an
# hour): -DVOXCAP_PREBUILT_CODEBOOK=build/codebook/default.vxcb.
set(VOXCAP_PREBUILT_CODEBOOK "" CACHE FILEPATH "copy this default codebook instead of building it")
if(VOXCAP_PREBUILT_CODEBOOK)
  # Its index sidecar too, when there is one (else the first load builds it).
  set(copy_sidecar "")
  if(EXISTS "${VOXCAP_PREBUILT_CODEBOOK}.hnsw")
    set(copy_sidecar COMMAND ${CMAKE_COMMAND} -E copy ${VOXCAP_PREBUILT_CODEBOOK}.hnsw ${VOXCAP_DEFAULT_CODEBOOK}.hnsw)
  endif()
  add_custom_command(OUTPUT ${VOXCAP_DEFAULT_CODEBOOK}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/codebook
    COMMAND ${CMAKE_COMMAND} -E copy ${VOXCAP_PREBUILT_CODEBOOK} ${VOXCAP_DEFAULT_CODEBOOK}
    ${copy_sidecar}
    DEPENDS ${VOXCAP_PREBUILT_CODEBOOK}
    COMMENT "Copying the default pose codebook from ${VOXCAP_PREBUILT_CODEBOOK}"
    VERBATIM)
else()
  add_custom_command(OUTPUT ${VOXCAP_DEFAULT_CODEBOOK}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/codebook
    COMMAND ${CMAKE_COMMAND} -E env TSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/tsan.supp
            $<TARGET_FILE:voxcap-codebook> build ${PROJECT_SOURCE_DIR}/data/mocap/cmu ${VOXCAP_MORE_CLIPS_DIR}
            --fps 30 --render hull -o ${VOXCAP_DEFAULT_CODEBOOK}
    DEPENDS voxcap-codebook ${VOXCAP_DEFAULT_CLIPS} ${VOXCAP_MORE_CLIPS_STAMP}
    COMMENT "Building the default pose codebook"
    VERBATIM)
endif()
add_custom_target(default_codebook ALL DEPENDS ${VOXCAP_DEFAULT_CODEBOOK})
