# libFuzzer targets for every parser of user-written input (tests/fuzz/README.md). Built only
# with -DFARM_FUZZ=ON under clang (the fuzz preset); run by tests/fuzz/run.sh.
foreach(target bvh asf database camera spec gltf motion)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE farm_warnings)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_bvh PRIVATE farm::sim)
target_link_libraries(fuzz_asf PRIVATE farm::sim)
target_link_libraries(fuzz_database PRIVATE farm::sim)
target_link_libraries(fuzz_motion PRIVATE farm::sim)
target_link_libraries(fuzz_camera PRIVATE farm::camera)
target_link_libraries(fuzz_spec PRIVATE farm::pipeline)
target_link_libraries(fuzz_gltf PRIVATE farm::pipeline farm::skin)
