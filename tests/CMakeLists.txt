find_package(GTest REQUIRED)
add_executable(ssvis_tests
  test_stages.cpp
  test_io.cpp
  test_camera.cpp
  test_scene.cpp
  test_cli.cpp
  test_real.cpp
  test_eval.cpp
  test_lanes.cpp
  test_memory.cpp
)
if(SSVIS_GL)
  target_sources(ssvis_tests PRIVATE test_gl.cpp)
  target_link_libraries(ssvis_tests PRIVATE OpenGL::OpenGL OpenGL::EGL)
endif()
target_link_libraries(ssvis_tests PRIVATE ssvis ZLIB::ZLIB nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_include_directories(ssvis_tests PRIVATE ${PROJECT_SOURCE_DIR}/src)
include(GoogleTest)
gtest_discover_tests(ssvis_tests DISCOVERY_TIMEOUT 60)
add_dependencies(ssvis_tests ssvis_cli)
target_compile_definitions(ssvis_tests PRIVATE SSVIS_CLI="$<TARGET_FILE:ssvis_cli>")
target_compile_definitions(ssvis_tests PRIVATE SSVIS_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
