# mmnav_add_stubs(<module target>): after every build of the module, write its
# type stub mmnav/_core.pyi with pybind11-stubgen (cmake/stubgen.py) and
# install it beside the module (component "python": it ships in the wheel and
# lands next to the .so of an editable install).  py.typed is installed with
# it: an editable install keeps the .so and the stub in site-packages/mmnav,
# and type checkers read stubs of an installed package only beside py.typed.
# Needs pybind11-stubgen and numpy in the build's Python; any stubgen warning
# fails the build.
function(mmnav_add_stubs target)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy, pybind11_stubgen"
                  RESULT_VARIABLE missing OUTPUT_QUIET ERROR_QUIET)
  if(missing)
    message(FATAL_ERROR "MMNAV_STUBS=ON generates mmnav/_core.pyi with pybind11-stubgen, which needs the "
                        "packages pybind11-stubgen and numpy in ${Python_EXECUTABLE}: install them "
                        "(pip install pybind11-stubgen numpy) or configure with -DMMNAV_STUBS=OFF.")
  endif()
  set(dir ${PROJECT_BINARY_DIR}/stubs)
  set(stub ${dir}/mmnav/_core.pyi)
  set(script ${PROJECT_SOURCE_DIR}/cmake/stubgen.py)
  add_custom_command(OUTPUT ${stub}
    COMMAND ${Python_EXECUTABLE} ${script} $<TARGET_FILE:${target}> ${dir}
    DEPENDS ${target} ${script}
    COMMENT "Generating mmnav/_core.pyi (pybind11-stubgen)"
    VERBATIM)
  add_custom_target(${target}_stubs ALL DEPENDS ${stub})
  install(FILES ${stub} ${PROJECT_SOURCE_DIR}/python/mmnav/py.typed DESTINATION mmnav COMPONENT python)
endfunction()
