find_package(GTest REQUIRED)
add_executable(ssvis_tests
  test_stages.cpp
  test_io.cpp
)
target_link_libraries(ssvis_tests PRIVATE ssvis GTest::gtest GTest::gtest_main)
target_include_directories(ssvis_tests PRIVATE ${PROJECT_SOURCE_DIR}/src)
include(GoogleTest)
gtest_discover_tests(ssvis_tests DISCOVERY_TIMEOUT 60)
