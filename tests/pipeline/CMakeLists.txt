find_package(OpenCV CONFIG REQUIRED COMPONENTS core calib3d imgcodecs)
add_executable(pipeline_tests
  plot_test.cpp
  render_bridge_test.cpp
  farm_test.cpp
  video_test.cpp
  preview_test.cpp
  flow_qa_test.cpp
  realism_test.cpp)
target_link_libraries(pipeline_tests PRIVATE farm::pipeline farm::sim farm::render GTest::gtest_main
                                             nlohmann_json::nlohmann_json fmt::fmt opencv_core
                                             opencv_calib3d opencv_imgcodecs farm_warnings)
target_compile_definitions(pipeline_tests PRIVATE FARM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(pipeline_tests DISCOVERY_TIMEOUT 60)

add_test(NAME cli.actionfarm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:actionfarm>)
