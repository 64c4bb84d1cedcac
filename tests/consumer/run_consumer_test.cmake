# Installs mmnav's devel component into a scratch prefix, then configures,
# builds and runs tests/consumer/project against it with find_package(mmnav):
# both of its programs must exit 0.
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${MMNAV_BINARY_DIR} --component devel --prefix ${WORK_DIR}/prefix
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "install of the devel component failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${MMNAV_SOURCE_DIR}/tests/consumer/project -B ${WORK_DIR}/build
  -G ${CMAKE_GENERATOR} -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "configuring the consumer project failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR}/build RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "building the consumer project failed: ${rc}")
endif()
foreach(program consumer online_consumer)
  execute_process(COMMAND ${WORK_DIR}/build/${program} RESULT_VARIABLE rc OUTPUT_VARIABLE out)
  message(STATUS "${program} said: ${out}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "the consumer program ${program} failed: ${rc}")
  endif()
endforeach()
