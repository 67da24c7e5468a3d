cmake_minimum_required(VERSION 3.25)
project(actionfarm VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(FARM_WERROR "Treat warnings as errors" OFF)
option(FARM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(FARM_BUILD_TESTS "Build the GoogleTest suites" ON)
option(FARM_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(FARM_FUZZ "Build the libFuzzer targets (clang only; tests/fuzz/README.md)" OFF)

# Warnings as an INTERFACE target every farm target links.
add_library(farm_warnings INTERFACE)
target_compile_options(farm_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                                               -Wno-sign-conversion)
# No fused multiply-adds: with a -march that has FMA, GCC would otherwise fuse a * b + c (rounded
# once instead of twice), and renders would differ between builds (x86-64-v3 checked: same bytes).
target_compile_options(farm_warnings INTERFACE -ffp-contract=off)
if(FARM_WERROR)
  target_compile_options(farm_warnings INTERFACE -Werror)
endif()
if(FARM_SANITIZE)
  # -Wno-restrict: GCC 12 reports false -Wrestrict positives inside std::string when ASan
  # instrumentation meets -O2 (GCC bug 105329); the unsanitized builds keep the warning.
  target_compile_options(farm_warnings INTERFACE -fsanitize=address,undefined
                                                 -fno-sanitize-recover=all -fno-omit-frame-pointer
                                                 -Wno-restrict)
  target_link_options(farm_warnings INTERFACE -fsanitize=address,undefined)
endif()
if(FARM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FARM_FUZZ needs clang++ (libFuzzer): use the fuzz preset")
  endif()
  # Every library is instrumented for coverage and checked by ASan + UBSan; the fuzz targets
  # alone link libFuzzer's main (tests/fuzz/CMakeLists.txt).
  target_compile_options(farm_warnings INTERFACE -fsanitize=fuzzer-no-link,address,undefined
                                                 -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_link_options(farm_warnings INTERFACE -fsanitize=address,undefined)
endif()

find_package(glm CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)

add_subdirectory(sim)
add_subdirectory(skin)
add_subdirectory(camera)
add_subdirectory(render)
add_subdirectory(pipeline)

if(FARM_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  add_subdirectory(tests)
endif()
# Benchmarks are built by the normal build and run on demand (never by ctest).
if(FARM_BUILD_BENCH)
  add_subdirectory(tests/bench)
endif()
if(FARM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
