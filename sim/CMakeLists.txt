add_subdirectory(base)

# The vocabulary is compiled into the library so `actionfarm` runs without the source tree.
set(FARM_VOCABULARY ${PROJECT_SOURCE_DIR}/assets/actions/vocabulary.json)
set(FARM_VOCABULARY_CPP ${CMAKE_CURRENT_BINARY_DIR}/builtin_vocabulary.cpp)
add_custom_command(
  OUTPUT ${FARM_VOCABULARY_CPP}
  COMMAND ${CMAKE_COMMAND} -DIN=${FARM_VOCABULARY} -DOUT=${FARM_VOCABULARY_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  DEPENDS ${FARM_VOCABULARY} ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  COMMENT "Embedding assets/actions/vocabulary.json")

# The BVH name maps of assets/mocap/ are compiled in too (`--map cmu|daz|acclaim`).
set(FARM_MOCAP_MAPS_CPP)
foreach(pair "cmu;kMapCmu" "daz;kMapDaz" "acclaim;kMapAcclaim")
  list(GET pair 0 map)
  list(GET pair 1 name)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/builtin_map_${map}.cpp)
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${CMAKE_COMMAND} -DIN=${PROJECT_SOURCE_DIR}/assets/mocap/${map}.json -DOUT=${out}
            -DNAME=${name} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
    DEPENDS ${PROJECT_SOURCE_DIR}/assets/mocap/${map}.json ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
    COMMENT "Embedding assets/mocap/${map}.json")
  list(APPEND FARM_MOCAP_MAPS_CPP ${out})
endforeach()

add_library(farm_sim
  src/skeleton.cpp
  src/profile.cpp
  src/channel.cpp
  src/action.cpp
  src/database.cpp
  src/builtin.cpp
  src/clip.cpp
  src/mutation.cpp
  src/variation.cpp
  src/bvh.cpp
  src/bvh_motion.cpp
  src/asf_amc.cpp
  src/bvh_map_infer.cpp
  src/mocap.cpp
  src/capture_fit.cpp
  ${FARM_VOCABULARY_CPP}
  ${FARM_MOCAP_MAPS_CPP})
add_library(farm::sim ALIAS farm_sim)
target_include_directories(farm_sim PUBLIC include)
target_link_libraries(farm_sim PUBLIC farm::base glm::glm
                               PRIVATE nlohmann_json::nlohmann_json fmt::fmt farm_warnings)
