find_package(benchmark REQUIRED)
add_executable(ssvis_bench_stages bench_stages.cpp)
target_link_libraries(ssvis_bench_stages PRIVATE ssvis benchmark::benchmark)

# The A/B driver (bench/ab/run): this tree's renderer against another
# revision's in one process. Its side against this tree's headers is
# compiled with the rest, so that an API change that would break the driver
# breaks the build; the driver itself is built where SSVIS_AB_OLD names the
# other revision's source tree, whose library bench/ab/run has built in its
# build/ with the namespace renamed (-Dssvis=ssvis_old).
add_library(ssvis_ab_side OBJECT ab/side.cpp)
target_link_libraries(ssvis_ab_side PRIVATE ssvis)
set(SSVIS_AB_OLD "" CACHE PATH "bench/ab/run: the other revision's source tree (its library in build/)")
if(SSVIS_AB_OLD)
  add_library(ssvis_ab_old_side OBJECT ab/side.cpp)
  target_include_directories(ssvis_ab_old_side PRIVATE ${SSVIS_AB_OLD}/include)
  target_compile_definitions(ssvis_ab_old_side PRIVATE ssvis=ssvis_old SSVIS_AB_SIDE=ssvis_ab_old)
  target_link_libraries(ssvis_ab_old_side PRIVATE OpenMP::OpenMP_CXX)
  add_executable(ssvis_ab ab/main.cpp $<TARGET_OBJECTS:ssvis_ab_side> $<TARGET_OBJECTS:ssvis_ab_old_side>)
  target_link_libraries(ssvis_ab PRIVATE ssvis ${SSVIS_AB_OLD}/build/libssvis.a PNG::PNG OpenMP::OpenMP_CXX)
endif()
