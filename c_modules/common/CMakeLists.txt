# Shared glue for the thin LCM mains: URL, signal handling, RIG_STATUS reports.
add_library(hhr_process INTERFACE)
target_include_directories(hhr_process INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hhr_process INTERFACE hhr_lcmtypes_cpp lcm)

# hhr-msg-echo: decodes payloads with the C++ bindings and re-encodes them
# (cross-language round-trip tests), or publishes them on the bus.
add_executable(hhr-msg-echo src/msg_echo.cpp)
target_link_libraries(hhr-msg-echo PRIVATE hhr_process)

# hhr-logger: lcm-logger's file format without its message loss under load.
add_executable(hhr-logger src/logger.cpp)
target_link_libraries(hhr-logger PRIVATE hhr_process)

# hhr_config: the one checked-TOML reader (documented keys, unknown keys
# rejected, --set overrides, file:line:col errors); toml++ stays private.
find_package(PkgConfig REQUIRED)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
add_library(hhr_config STATIC src/config.cpp)
target_include_directories(hhr_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hhr_config PRIVATE PkgConfig::TOMLPP)
target_compile_options(hhr_config PRIVATE -Wall -Wextra)
set_target_properties(hhr_config PROPERTIES POSITION_INDEPENDENT_CODE ON)

# hhr_latency: the latency tracker of the mains (header only, no LCM).
add_library(hhr_latency INTERFACE)
target_include_directories(hhr_latency INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
