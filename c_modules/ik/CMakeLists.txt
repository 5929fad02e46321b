# Kinematics of the five-axis drawing robot and the single-axis spray robot
# (pure library, no LCM) and the hhr-ik process (thin LCM main).

add_library(hhr_ik STATIC src/delta.cpp src/five_axis.cpp src/single_axis.cpp src/processor.cpp src/config.cpp)
target_include_directories(hhr_ik PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# config/robots/*.toml through the common checked-TOML reader (hhr_config)
target_link_libraries(hhr_ik PUBLIC Eigen3::Eigen hhr_config)
target_compile_options(hhr_ik PRIVATE -Wall -Wextra)
set_target_properties(hhr_ik PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_executable(hhr-ik src/main.cpp)
target_link_libraries(hhr-ik PRIVATE hhr_ik hhr_process hhr_latency)
target_compile_options(hhr-ik PRIVATE -Wall -Wextra)

# Benchmarks for `make bench-ik` (timings, round trips, workspace, bus latency).
add_executable(hhr-ik-bench bench/ik_bench.cpp)
target_link_libraries(hhr-ik-bench PRIVATE hhr_ik hhr_process)
target_compile_options(hhr-ik-bench PRIVATE -Wall -Wextra)
