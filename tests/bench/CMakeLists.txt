find_package(benchmark REQUIRED)
add_executable(femrad_bench mesher_bench.cpp)
target_link_libraries(femrad_bench PRIVATE femrad::engine benchmark::benchmark femrad_warnings)
