find_package(benchmark REQUIRED)
add_executable(ssvis_bench_stages bench_stages.cpp)
target_link_libraries(ssvis_bench_stages PRIVATE ssvis benchmark::benchmark)
