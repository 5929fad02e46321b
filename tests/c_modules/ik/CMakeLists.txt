include(GoogleTest)
find_package(tomlplusplus REQUIRED)
add_executable(test_ik test_delta.cpp test_five_axis.cpp test_single_axis.cpp test_motor.cpp test_processor.cpp
               test_config.cpp)
target_link_libraries(test_ik PRIVATE hhr_ik GTest::gtest_main)
target_compile_definitions(test_ik PRIVATE HHR_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_compile_options(test_ik PRIVATE -Wall -Wextra)
gtest_discover_tests(test_ik)

# The same tests and library sources under AddressSanitizer + UBSan (the
# library takes untrusted numbers from the bus: overflow or UB must show).
set(_ik_src ${CMAKE_SOURCE_DIR}/c_modules/ik/src)
add_executable(test_ik_sanitized test_delta.cpp test_five_axis.cpp test_single_axis.cpp test_motor.cpp
               test_processor.cpp test_config.cpp ${_ik_src}/delta.cpp ${_ik_src}/five_axis.cpp
               ${_ik_src}/single_axis.cpp ${_ik_src}/processor.cpp ${_ik_src}/config.cpp
               ${CMAKE_SOURCE_DIR}/c_modules/common/src/config.cpp)
target_include_directories(test_ik_sanitized PRIVATE ${CMAKE_SOURCE_DIR}/c_modules/ik/include
                           ${CMAKE_SOURCE_DIR}/c_modules/common/include)
target_link_libraries(test_ik_sanitized PRIVATE Eigen3::Eigen tomlplusplus::tomlplusplus GTest::gtest_main)
target_compile_definitions(test_ik_sanitized PRIVATE HHR_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_compile_options(test_ik_sanitized PRIVATE -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined
                       -fno-sanitize-recover=all)
target_link_options(test_ik_sanitized PRIVATE -fsanitize=address,undefined)
add_test(NAME ik.sanitized COMMAND test_ik_sanitized)
