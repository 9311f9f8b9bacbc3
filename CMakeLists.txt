cmake_minimum_required(VERSION 3.25)
project(femrad VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(FEMRAD_WERROR "Treat compiler warnings as errors" OFF)
option(FEMRAD_BUILD_TESTS "Build the test suite" ON)
option(FEMRAD_BUILD_BENCHMARKS "Build the benchmarks" ON)

# One place for warnings: every femrad target links this.
add_library(femrad_warnings INTERFACE)
target_compile_options(femrad_warnings INTERFACE -Wall -Wextra -Wdouble-promotion
                                                 $<$<BOOL:${FEMRAD_WERROR}>:-Werror>)

find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(TBB REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(CGAL REQUIRED)
find_package(embree 3 REQUIRED)
# MPI (Debian's libopenmpi-dev): `femrad solve` under mpirun solves one job on several
# processes (docs/cluster.md). On by default where MPI is found; without it the program
# is the same but for that.
find_package(MPI COMPONENTS CXX)
option(FEMRAD_MPI "Build femrad solve for mpirun" ${MPI_CXX_FOUND})
if(FEMRAD_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "FEMRAD_MPI is ON but no MPI was found (apt-get install libopenmpi-dev)")
endif()

enable_testing()

add_subdirectory(engine)
add_subdirectory(server)
if(FEMRAD_BUILD_TESTS)
  add_subdirectory(tests)
endif()
