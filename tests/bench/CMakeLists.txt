find_package(benchmark CONFIG REQUIRED)
add_executable(sim_bench sim_bench.cpp)
target_link_libraries(sim_bench PRIVATE farm::sim benchmark::benchmark farm_warnings)

add_executable(skin_bench skin_bench.cpp)
target_link_libraries(skin_bench PRIVATE farm::skin farm::pipeline farm::sim benchmark::benchmark
                                         farm_warnings)

find_package(TBB CONFIG REQUIRED)
add_executable(render_bench render_bench.cpp)
target_link_libraries(render_bench PRIVATE farm::render farm::pipeline farm::skin farm::sim TBB::tbb
                                           benchmark::benchmark farm_warnings)

add_executable(pipeline_bench pipeline_bench.cpp)
target_link_libraries(pipeline_bench PRIVATE farm::pipeline farm::render farm::skin farm::sim
                                             farm::camera TBB::tbb benchmark::benchmark
                                             farm_warnings)
