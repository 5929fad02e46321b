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
