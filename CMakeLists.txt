cmake_minimum_required(VERSION 3.25)
project(hybridtrack VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Hybrid magneto-optic tracking for surgical navigation")

set(CMAKE_CXX_STANDARD 23)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(HYBRIDTRACK_BUILD_TESTS "Build the test suite" ON)
option(HYBRIDTRACK_BUILD_BENCH "Build the Google Benchmark suites" ON)
option(HYBRIDTRACK_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" OFF)
option(HYBRIDTRACK_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang; the fuzz preset)" OFF)

# Every dependency is a Debian package; nothing is vendored.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(OpenIGTLink REQUIRED)  # Debian libopenigtlink-dev 1.11: variables only, no imported target

include(cmake/HybridtrackTarget.cmake)

add_subdirectory(src/core)
add_subdirectory(src/registration)
add_subdirectory(src/io)
add_subdirectory(src/devices)
add_subdirectory(src/emulators)
add_subdirectory(src/field)
add_subdirectory(src/detection)
add_subdirectory(src/fusion)
add_subdirectory(src/igtl)
add_subdirectory(src/sim)
add_subdirectory(src/simdevices)
add_subdirectory(src/experiments)
add_subdirectory(src/session)
add_subdirectory(apps/hybridtrack)

if(HYBRIDTRACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(HYBRIDTRACK_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

if(HYBRIDTRACK_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
