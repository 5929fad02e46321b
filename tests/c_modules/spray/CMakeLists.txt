# The spray planner's own source under ASan/UBSan (cmake/hhr.cmake).
hhr_sanitized_gtest(test_spray_planner TEST test_spray_planner.cpp
                    LIBRARY_SOURCES ${CMAKE_SOURCE_DIR}/c_modules/spray/src/spray_planner.cpp
                    INCLUDE ${CMAKE_SOURCE_DIR}/c_modules/spray/include)
target_link_libraries(test_spray_planner PRIVATE Eigen3::Eigen mvec)
