# The spray planner's hot loops (thesis ch. 6.2): face selection, the density map's
# kernels, edge weights, the DP solver and the first-segment simulation, as a pure C++
# library and its Python binding build/python/hhr_spray_ext*.so, which
# hhr.spray.planner imports (the numpy functions there are the reference).
add_library(hhr_spray STATIC src/spray_planner.cpp)
target_include_directories(hhr_spray PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# mvec: glibc's vector math (exp over 2 or 4 lanes), part of libc6
target_link_libraries(hhr_spray PUBLIC Eigen3::Eigen mvec)
set_target_properties(hhr_spray PROPERTIES POSITION_INDEPENDENT_CODE ON)
# -fno-semantic-interposition: calls inside the library (gauss_row, sample, ...) may be inlined
# instead of going through the PLT, as no program replaces them
target_compile_options(hhr_spray PRIVATE -Wall -Wextra -fno-semantic-interposition)

# the Python binding (cmake/hhr.cmake)
hhr_python_extension(hhr_spray_ext SOURCES src/bindings.cpp LINK hhr_spray
                     WITHOUT "the planner's fast path is not built")
