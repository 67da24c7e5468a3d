add_library(farm_base src/check.cpp src/io.cpp src/json.cpp)
add_library(farm::base ALIAS farm_base)
target_include_directories(farm_base PUBLIC include)
target_link_libraries(farm_base PUBLIC glm::glm nlohmann_json::nlohmann_json PRIVATE farm_warnings)
