# The octree's own source under ASan/UBSan (cmake/hhr.cmake).
hhr_sanitized_gtest(test_octree TEST test_octree.cpp
                    LIBRARY_SOURCES ${CMAKE_SOURCE_DIR}/c_modules/octree/src/octree.cpp
                    INCLUDE ${CMAKE_SOURCE_DIR}/c_modules/octree/include)
