find_package(benchmark REQUIRED)
add_executable(femrad_bench formfactor_bench.cpp mesher_bench.cpp solve_bench.cpp)
target_link_libraries(femrad_bench PRIVATE femrad::engine benchmark::benchmark_main
                                           femrad_warnings)
