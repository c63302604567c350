# ctest helper: build a codebook with --render RENDER from CLIP, then check
# that `info` reports that render (the file's header, not the command line).
execute_process(COMMAND ${TOOL} --threads 2 build ${CLIP} --fps 10 --render ${RENDER} -o ${OUT}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "build failed (${rc}): ${err}")
endif()
execute_process(COMMAND ${TOOL} info ${OUT} RESULT_VARIABLE rc OUTPUT_VARIABLE info)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "info failed (${rc})")
endif()
if(NOT info MATCHES ", ${RENDER} render,")
  message(FATAL_ERROR "built with --render ${RENDER}, the file says: ${info}")
endif()
message(STATUS "${info}")
