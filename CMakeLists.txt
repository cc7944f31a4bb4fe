cmake_minimum_required(VERSION 3.25)
project(kinespec VERSION 0.2.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(KINESPEC_BUILD_TESTS "Build the GoogleTest suite" ON)
option(KINESPEC_BUILD_BENCH "Build the benchmarks in bench/ (not run by ctest)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  message(STATUS "No CMAKE_BUILD_TYPE given; pass -DCMAKE_BUILD_TYPE=Release for an optimised build")
endif()

add_compile_options(-Wall -Wextra -Wpedantic)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

add_subdirectory(dsp)
add_subdirectory(mocap)
add_subdirectory(proto)
add_subdirectory(stream)
add_subdirectory(room)
add_subdirectory(tools)

if(KINESPEC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(KINESPEC_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
