# mmnav: global path planner for legged robots and drones on non-planar terrain.
#
# One static PIC core library (mmnav_core, exported as mmnav::core) is linked by
# the GoogleTest programs, the Google Benchmark programs and the pybind11 module
# mmnav._core.  Sources are globbed by directory so that adding a concept means
# adding files, not editing this file:
#   cpp/src/*.cpp            -> mmnav_core
#   bindings/*.cpp           -> mmnav._core (Python module)
#   tests/cpp/test_*.cpp     -> one gtest program each
#   benchmarks/cpp/bench_*.cpp -> one Google Benchmark program each
cmake_minimum_required(VERSION 3.20)
# C is required: Debian's PCL config pulls in VTK, whose MPI target needs it.
project(mmnav VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MMNAV_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MMNAV_BUILD_BENCHMARKS "Build the Google Benchmark programs" OFF)
option(MMNAV_BUILD_PYTHON "Build the pybind11 module mmnav._core" ON)
option(MMNAV_SANITIZE "Build core and tests with ASan and UBSan" OFF)
option(MMNAV_STUBS "Generate the type stub mmnav/_core.pyi with pybind11-stubgen (with MMNAV_BUILD_PYTHON)" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PCL 1.10 REQUIRED COMPONENTS common io filters sample_consensus segmentation features kdtree search)
find_package(fcl REQUIRED)
find_package(ompl REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)

set(MMNAV_WARNINGS -Wall -Wextra)
if(MMNAV_SANITIZE)
  set(MMNAV_SAN_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
endif()

# ---------------------------------------------------------------- core library
file(GLOB MMNAV_CORE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/cpp/src/*.cpp)
add_library(mmnav_core STATIC ${MMNAV_CORE_SOURCES})
add_library(mmnav::core ALIAS mmnav_core)
set_target_properties(mmnav_core PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME core OUTPUT_NAME mmnav_core)
target_include_directories(mmnav_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:include>)
target_compile_options(mmnav_core PRIVATE ${MMNAV_WARNINGS})
# A sanitized core is only usable by code compiled the same way (Eigen's
# allocator differs under ASan), so the flags are part of its interface.
target_compile_options(mmnav_core PUBLIC ${MMNAV_SAN_FLAGS})
target_link_options(mmnav_core PUBLIC ${MMNAV_SAN_FLAGS})
# Public: only Eigen appears in public headers.  PCL, FCL and OMPL are private
# implementation details, but a static library still needs them at link time.
target_link_libraries(mmnav_core
  PUBLIC Eigen3::Eigen
  PRIVATE ${PCL_LIBRARIES} ${OMPL_LIBRARIES} fcl OpenMP::OpenMP_CXX Threads::Threads)
target_include_directories(mmnav_core SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OMPL_INCLUDE_DIRS})
target_compile_definitions(mmnav_core PRIVATE ${PCL_DEFINITIONS})

# ---------------------------------------------------------------- python module
if(MMNAV_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 2.11 CONFIG REQUIRED)
  file(GLOB MMNAV_BINDING_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bindings/*.cpp)
  pybind11_add_module(_core MODULE ${MMNAV_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE mmnav_core)
  target_compile_options(_core PRIVATE ${MMNAV_WARNINGS})
  install(TARGETS _core LIBRARY DESTINATION mmnav COMPONENT python)
  if(MMNAV_STUBS)
    include(cmake/MmnavStubs.cmake)
    mmnav_add_stubs(_core)
  endif()
endif()

# ---------------------------------------------------------------- C++ package
# Installed under the "devel" component; the wheel installs only "python"
# (pyproject: install.components), so the C++ package never lands in a wheel.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS mmnav_core EXPORT mmnavTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel)
install(DIRECTORY cpp/include/mmnav DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
install(EXPORT mmnavTargets NAMESPACE mmnav:: FILE mmnavTargets.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mmnav COMPONENT devel)
configure_package_config_file(cmake/mmnavConfig.cmake.in
  ${PROJECT_BINARY_DIR}/mmnavConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mmnav)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/mmnavConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/mmnavConfig.cmake ${PROJECT_BINARY_DIR}/mmnavConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mmnav COMPONENT devel)

# ---------------------------------------------------------------- tests
if(MMNAV_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # Tests that time planners against their budgets (or Ctrl-C against its
  # 0.5 s bound) run alone: under `ctest -j` on a 2-core machine a compile in
  # the package-consumer test beside them delayed a planner's threads by 90 ms.
  set(MMNAV_TIMED_TESTS test_cancel test_ompl_planner)
  file(GLOB MMNAV_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/cpp/test_*.cpp)
  foreach(src ${MMNAV_TEST_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE mmnav_core GTest::gtest_main)
    target_compile_options(${name} PRIVATE ${MMNAV_WARNINGS})
    target_compile_definitions(${name} PRIVATE MMNAV_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
    if(name IN_LIST MMNAV_TIMED_TESTS)
      gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE)
    else()
      gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
    endif()
  endforeach()

  # The installed CMake package really works: install the devel component into
  # a scratch prefix and build a tiny consumer project against it.
  add_test(NAME cmake_package_consumer
    COMMAND ${CMAKE_COMMAND}
      -DMMNAV_BINARY_DIR=${PROJECT_BINARY_DIR}
      -DMMNAV_SOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DWORK_DIR=${PROJECT_BINARY_DIR}/consumer_test
      -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
      -P ${PROJECT_SOURCE_DIR}/tests/consumer/run_consumer_test.cmake)
  set_tests_properties(cmake_package_consumer PROPERTIES TIMEOUT 300)
endif()

# ---------------------------------------------------------------- benchmarks
if(MMNAV_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  file(GLOB MMNAV_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/benchmarks/cpp/bench_*.cpp)
  foreach(src ${MMNAV_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE mmnav_core benchmark::benchmark)
    target_compile_options(${name} PRIVATE ${MMNAV_WARNINGS})
  endforeach()
endif()
