cmake_minimum_required(VERSION 3.25)
project(ssvis VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SSVIS_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
add_compile_options(-Wall -Wextra)
# No fused multiply-adds behind our back: a vectorized loop body and its
# scalar remainder must round alike, or results would depend on where a
# thread's range or a chunk starts.
add_compile_options(-ffp-contract=off)
# sqrt never sets errno and no code traps on FP exceptions, so loops with
# square roots and masked divisions vectorize. Results stay IEEE (no fast-math).
add_compile_options(-fno-math-errno -fno-trapping-math)
if(SSVIS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# The projection and the image stages vectorize well with AVX2. ssvis is
# built where it runs (CI too), so use it when this machine has it.
option(SSVIS_AVX2 "Build for x86-64-v3 (AVX2) when the build machine supports it" ON)
option(SSVIS_AVX512 "With SSVIS_AVX2: build for x86-64-v4 (AVX-512) when the build machine supports it" ON)
if(SSVIS_AVX2 AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  include(CheckCXXSourceRuns)
  set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
  check_cxx_source_runs("int main() { return __builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\") ? 0 : 1; }" SSVIS_HOST_HAS_AVX2)
  unset(CMAKE_REQUIRED_FLAGS)
  # And x86-64-v4 (AVX-512) where the machine has that too: the vector
  # kernels choose 16 lanes at run time either way (wide.hpp), but the
  # loops GCC vectorizes itself (the pyramid's, the level maps', the fill's
  # byte passes) then use AVX-512 as well: in bench/ab/run on the 2-core
  # VM, the pyramid -6..-9% and the frame -1.5..-2.4% in three runs
  # (docs/performance.md, twenty-fifth round).
  # None of those loops reduces floats, so the same bits.
  if(SSVIS_AVX512 AND SSVIS_HOST_HAS_AVX2)  # (no test to run otherwise)
    set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v4")
    check_cxx_source_runs("int main() { return __builtin_cpu_supports(\"x86-64-v4\") ? 0 : 1; }" SSVIS_HOST_HAS_AVX512)
    unset(CMAKE_REQUIRED_FLAGS)
  endif()
  if(SSVIS_AVX512 AND SSVIS_HOST_HAS_AVX512)
    add_compile_options(-march=x86-64-v4)
  elseif(SSVIS_HOST_HAS_AVX2)
    add_compile_options(-march=x86-64-v3)
  endif()
endif()

find_package(OpenMP REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)

add_library(ssvis STATIC
  src/cloud.cpp
  src/huge_pages.cpp
  src/camera.cpp
  src/scene.cpp
  src/renderer.cpp
  src/backend.cpp
  src/cpu/project.cpp
  src/cpu/pyramid.cpp
  src/cpu/level_map.cpp
  src/cpu/occlusion.cpp
  src/cpu/fill.cpp
  src/cpu/shade.cpp
  src/cpu/simd.cpp
  src/io/io_common.cpp
  src/io/ply.cpp
  src/io/pcd.cpp
  src/io/las.cpp
  src/io/text.cpp
  src/io/image_io.cpp
  src/eval/metrics.cpp
  src/eval/eval.cpp
  src/bench/bench.cpp
)
target_include_directories(ssvis PUBLIC include PRIVATE src)
# The evaluation runs tools/plot_eval.py from the source tree.
set_source_files_properties(src/eval/eval.cpp PROPERTIES COMPILE_DEFINITIONS SSVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(ssvis PUBLIC OpenMP::OpenMP_CXX PRIVATE PNG::PNG ZLIB::ZLIB nlohmann_json::nlohmann_json)

# The GL backend (issue: GPU backend): OpenGL 4.5 compute through libglvnd's
# EGL and OpenGL libraries; shaders/ embedded into the library at build time.
option(SSVIS_GL "Build the OpenGL 4.5 compute backend (needs libegl-dev, libopengl-dev)" ON)
if(SSVIS_GL)
  find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
  file(GLOB SSVIS_SHADERS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/shaders/*)
  set(SSVIS_SHADERS_CPP ${PROJECT_BINARY_DIR}/generated/shaders.cpp)
  string(REPLACE ";" "|" SSVIS_SHADER_LIST "${SSVIS_SHADERS}")  # one shell word
  add_custom_command(
    OUTPUT ${SSVIS_SHADERS_CPP}
    COMMAND ${CMAKE_COMMAND} "-DINPUTS=${SSVIS_SHADER_LIST}" -DOUT=${SSVIS_SHADERS_CPP}
            -P ${PROJECT_SOURCE_DIR}/cmake/embed_shaders.cmake
    DEPENDS ${SSVIS_SHADERS} ${PROJECT_SOURCE_DIR}/cmake/embed_shaders.cmake
    COMMENT "Embedding shaders/" VERBATIM)
  target_sources(ssvis PRIVATE src/gl/context.cpp src/gl/gl_renderer.cpp ${SSVIS_SHADERS_CPP})
  target_compile_definitions(ssvis PUBLIC SSVIS_HAVE_GL=1)
  target_link_libraries(ssvis PRIVATE OpenGL::OpenGL OpenGL::EGL)
endif()

add_executable(ssvis_cli apps/ssvis.cpp apps/commands.cpp)
set_target_properties(ssvis_cli PROPERTIES OUTPUT_NAME ssvis)
target_link_libraries(ssvis_cli PRIVATE ssvis nlohmann_json::nlohmann_json CLI11::CLI11)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()

add_executable(ssvis_calibrate tools/calibrate.cpp)
target_link_libraries(ssvis_calibrate PRIVATE ssvis)

# libFuzzer target for the readers (clang only): -DSSVIS_FUZZ=ON
option(SSVIS_FUZZ "Build the libFuzzer reader target (needs clang)" OFF)
if(SSVIS_FUZZ)
  add_executable(fuzz_readers fuzz/fuzz_readers.cpp)
  target_compile_options(fuzz_readers PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_readers PRIVATE -fsanitize=fuzzer,address,undefined)
  target_compile_options(ssvis PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
  target_include_directories(fuzz_readers PRIVATE src)  # io/io_common.hpp: the readers' parts
  target_link_libraries(fuzz_readers PRIVATE ssvis)
endif()

add_subdirectory(bench)
