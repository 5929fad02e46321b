# hhr_eskf: the pure estimator library (Eigen only: no LCM, no I/O, no
# allocation per sample). hhr_eskf_sim: synthetic motion/IMU/mocap for the
# tests and the bench. hhr-eskf: the thin LCM process. hhr-eskf-bench: the
# bench harness (no LCM). hhr-eskf-bus-bench: process latency over the bus.
add_library(hhr_eskf STATIC src/core.cpp src/filter.cpp src/delay_methods.cpp)
target_include_directories(hhr_eskf PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hhr_eskf PUBLIC Eigen3::Eigen)
target_compile_options(hhr_eskf PRIVATE -Wall -Wextra)
# Off by default: the binaries must run on any x86-64 (or ARM) machine. On: AVX2/FMA
# for the 16x16 covariance algebra (README: about 1.6x faster updates).
option(HHR_ESKF_NATIVE "build the ESKF library with -march=native" OFF)
if(HHR_ESKF_NATIVE)
  target_compile_options(hhr_eskf PUBLIC -march=native)
endif()

add_library(hhr_eskf_sim STATIC src/sim.cpp)
target_link_libraries(hhr_eskf_sim PUBLIC hhr_eskf)
target_compile_options(hhr_eskf_sim PRIVATE -Wall -Wextra)

# config/eskf.toml's keys, read by the common checked-TOML reader (hhr_config).
add_library(hhr_eskf_config STATIC src/config.cpp)
target_link_libraries(hhr_eskf_config PUBLIC hhr_eskf PRIVATE hhr_config)
target_compile_options(hhr_eskf_config PRIVATE -Wall -Wextra)

add_executable(hhr-eskf src/main.cpp)
target_link_libraries(hhr-eskf PRIVATE hhr_eskf hhr_eskf_config hhr_process hhr_latency)
target_compile_options(hhr-eskf PRIVATE -Wall -Wextra)

add_executable(hhr-eskf-bench bench/eskf_bench.cpp)
target_link_libraries(hhr-eskf-bench PRIVATE hhr_eskf_sim)
target_compile_options(hhr-eskf-bench PRIVATE -Wall -Wextra)

add_executable(hhr-eskf-bus-bench bench/eskf_bus_bench.cpp)
target_link_libraries(hhr-eskf-bus-bench PRIVATE hhr_eskf_sim hhr_process Threads::Threads)
target_compile_options(hhr-eskf-bus-bench PRIVATE -Wall -Wextra)
