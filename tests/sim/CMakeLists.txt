add_executable(sim_tests
  profile_test.cpp
  skeleton_test.cpp
  database_test.cpp
  vocabulary_test.cpp
  splice_test.cpp
  sync_mutation_test.cpp
  bvh_test.cpp
  mocap_test.cpp
  variation_test.cpp
  asf_amc_test.cpp
  captured_root_test.cpp)
target_link_libraries(sim_tests PRIVATE farm::sim GTest::gtest_main fmt::fmt farm_warnings)
target_compile_definitions(sim_tests PRIVATE FARM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(sim_tests DISCOVERY_TIMEOUT 60)
if(TARGET actionfarm)
  add_test(NAME cli.mocap COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/mocap_cli_test.sh
                                  $<TARGET_FILE:actionfarm> ${PROJECT_SOURCE_DIR}/../shared)
endif()
