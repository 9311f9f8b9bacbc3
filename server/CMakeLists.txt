# femrad::io — scene, mesh and job JSON and OBJ import, shared by the CLI and the
# service.
add_library(femrad_io STATIC
  src/io/job_json.cpp
  src/io/json_util.cpp
  src/io/mesh_json.cpp
  src/io/model_export.cpp
  src/io/obj_import.cpp
  src/io/reference_cache.cpp
  src/io/scene_json.cpp
)
add_library(femrad::io ALIAS femrad_io)
target_include_directories(femrad_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(femrad_io
  PUBLIC femrad::engine nlohmann_json::nlohmann_json
  PRIVATE tinyobjloader::tinyobjloader_double femrad_warnings)

# The schemas and the OpenAPI document, compiled in (served at /schemas and
# /openapi.json).
file(GLOB FEMRAD_SCHEMA_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/schema/*.json)
set(FEMRAD_EMBEDDED_CPP ${CMAKE_CURRENT_BINARY_DIR}/embedded_schemas.cpp)
# A list cannot be one argument of a command: "|" separates the paths instead.
string(REPLACE ";" "|" FEMRAD_SCHEMA_ARG "${FEMRAD_SCHEMA_FILES}")
add_custom_command(
  OUTPUT ${FEMRAD_EMBEDDED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${FEMRAD_EMBEDDED_CPP} "-DFILES=${FEMRAD_SCHEMA_ARG}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${FEMRAD_SCHEMA_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding schema/*.json"
  VERBATIM)

# The HTTP job service (docs/service.md). cpp-httplib comes from pkg-config only; its
# Cflags select the ABI of Debian's shared library and are mandatory.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
add_library(femrad_service STATIC
  src/service/admission.cpp
  src/service/artefacts.cpp
  src/service/http.cpp
  src/service/job_documents.cpp
  src/service/jobs.cpp
  src/service/launch.cpp
  src/service/problem.cpp
  src/service/recovery.cpp
  src/service/store.cpp
  ${FEMRAD_EMBEDDED_CPP}
)
target_include_directories(femrad_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src/service)
target_link_libraries(femrad_service
  PUBLIC femrad::io femrad::engine
  PRIVATE PkgConfig::HTTPLIB femrad_warnings)
# One version: the project's (CMakeLists.txt), also in schema/openapi.json's info
# (service.lifecycle checks that they agree).
target_compile_definitions(femrad_service PRIVATE FEMRAD_VERSION="${PROJECT_VERSION}")

# The `femrad` executable: subcommands scenes, mesh, solve and serve.
add_executable(femrad src/main.cpp)
target_link_libraries(femrad PRIVATE femrad_service femrad::io femrad::engine femrad_warnings)
if(FEMRAD_MPI)
  target_sources(femrad PRIVATE src/cluster/mpi_cluster.cpp)
  target_link_libraries(femrad PRIVATE MPI::MPI_CXX)
  target_compile_definitions(femrad PRIVATE FEMRAD_MPI=1)
endif()
# The browser viewer's directory (clients/web), served at / unless --web says otherwise.
target_compile_definitions(femrad PRIVATE FEMRAD_WEB_DIR="${PROJECT_SOURCE_DIR}/clients/web"
                                          FEMRAD_VERSION="${PROJECT_VERSION}")
