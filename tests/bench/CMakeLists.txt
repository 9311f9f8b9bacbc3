find_package(benchmark REQUIRED)
add_executable(femrad_bench formfactor_bench.cpp mesher_bench.cpp montecarlo_bench.cpp
                            solve_bench.cpp)
target_link_libraries(femrad_bench PRIVATE femrad::engine benchmark::benchmark_main
                                           femrad_warnings)

# The service under load, and its overhead over `femrad solve` (make bench-service).
add_executable(femrad_service_load service_load.cpp)
target_link_libraries(femrad_service_load PRIVATE PkgConfig::HTTPLIB
                                                  nlohmann_json::nlohmann_json femrad_warnings)
add_dependencies(femrad_service_load femrad)
