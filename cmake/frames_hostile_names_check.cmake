# ctest helper: `voxcap-studio frames` on the real recording with a rig whose
# camera names are hostile ("../../escaped", "a/b", ".hidden"): every image
# must land inside OUT, those views named view<index>, the safe one by name.
set(src "${SRC}/tests/data/uu-infomcv-4cam-1person")
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}/data")
file(READ "${src}/rig.yaml" rig)
string(REPLACE "name: cam1" "name: \"../../escaped\"" rig "${rig}")
string(REPLACE "name: cam2" "name: \"a/b\"" rig "${rig}")
string(REPLACE "name: cam3" "name: \".hidden\"" rig "${rig}")
file(WRITE "${WORK}/data/rig.yaml" "${rig}")
set(views "")
foreach(c 1 2 3 4)
  string(APPEND views "  - {name: cam${c}, video: ${src}/cam${c}/video.avi, background: ${src}/cam${c}/background.avi}\n")
endforeach()
file(WRITE "${WORK}/data/dataset.yaml"
  "voxcap_dataset_version: 1\nkind: video\nname: hostile-names\nfps: 25\nrig: rig.yaml\nviews:\n${views}")
execute_process(COMMAND ${TOOL} frames ${WORK}/data/dataset.yaml --every 400 --format ppm --out ${WORK}/out/x
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "frames failed (${rc}): ${err}")
endif()
file(GLOB_RECURSE written RELATIVE "${WORK}" "${WORK}/*.ppm")
list(SORT written)
set(expected out/x/f00000_cam4.ppm out/x/f00000_view0.ppm out/x/f00000_view1.ppm out/x/f00000_view2.ppm
             out/x/f00400_cam4.ppm out/x/f00400_view0.ppm out/x/f00400_view1.ppm out/x/f00400_view2.ppm)
if(NOT written STREQUAL expected)
  message(FATAL_ERROR "images written: ${written}; expected: ${expected}")
endif()
message(STATUS "${out}")
