include(GoogleTest)
# The library's own source compiled into the test with ASan/UBSan, so memory
# errors in the tree (not only in the test) fail the test.
add_executable(test_octree test_octree.cpp ${CMAKE_SOURCE_DIR}/c_modules/octree/src/octree.cpp)
target_include_directories(test_octree PRIVATE ${CMAKE_SOURCE_DIR}/c_modules/octree/include)
target_link_libraries(test_octree PRIVATE GTest::gtest_main)
target_compile_options(test_octree PRIVATE -Wall -Wextra -fsanitize=address,undefined -fno-omit-frame-pointer)
target_link_options(test_octree PRIVATE -fsanitize=address,undefined)
gtest_discover_tests(test_octree)
