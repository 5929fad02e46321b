include(GoogleTest)
# The library's own source compiled into the test with ASan/UBSan (as the octree's test).
add_executable(test_spray_planner test_spray_planner.cpp ${CMAKE_SOURCE_DIR}/c_modules/spray/src/spray_planner.cpp)
target_include_directories(test_spray_planner PRIVATE ${CMAKE_SOURCE_DIR}/c_modules/spray/include)
target_link_libraries(test_spray_planner PRIVATE GTest::gtest_main)
target_compile_options(test_spray_planner PRIVATE -Wall -Wextra -fsanitize=address,undefined -fno-omit-frame-pointer)
target_link_options(test_spray_planner PRIVATE -fsanitize=address,undefined)
gtest_discover_tests(test_spray_planner)
