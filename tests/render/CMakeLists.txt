find_package(TBB CONFIG REQUIRED)
add_executable(render_tests
  environment_test.cpp
  fast_math_test.cpp
  render_test.cpp)
target_link_libraries(render_tests PRIVATE farm::render GTest::gtest_main TBB::tbb farm_warnings)
gtest_discover_tests(render_tests DISCOVERY_TIMEOUT 60)
