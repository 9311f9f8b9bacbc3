# femrad::io — scene, mesh and (later) job JSON and OBJ import, shared by the CLI and
# the service.
add_library(femrad_io STATIC
  src/io/job_json.cpp
  src/io/json_util.cpp
  src/io/mesh_json.cpp
  src/io/obj_import.cpp
  src/io/scene_json.cpp
)
add_library(femrad::io ALIAS femrad_io)
target_include_directories(femrad_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(femrad_io
  PUBLIC femrad::engine nlohmann_json::nlohmann_json
  PRIVATE tinyobjloader::tinyobjloader_double femrad_warnings)

# The `femrad` executable: subcommands scenes, mesh (and later solve, serve).
add_executable(femrad src/main.cpp)
target_link_libraries(femrad PRIVATE femrad::io femrad::engine femrad_warnings)
