include(GoogleTest)
add_executable(test_ik test_delta.cpp test_five_axis.cpp test_single_axis.cpp test_motor.cpp test_processor.cpp
               test_config.cpp)
target_link_libraries(test_ik PRIVATE hhr_ik GTest::gtest_main)
target_compile_definitions(test_ik PRIVATE HHR_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_compile_options(test_ik PRIVATE -Wall -Wextra)
gtest_discover_tests(test_ik)
