# The spray planner's hot loops (thesis ch. 6.2): face selection, the density map's
# kernels, edge weights, the DP solver and the first-segment simulation, as a pure C++
# library and its Python binding build/python/hhr_spray_ext*.so, which
# hhr.spray.planner imports (the numpy functions there are the reference).
add_library(hhr_spray STATIC src/spray_planner.cpp)
target_include_directories(hhr_spray PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hhr_spray PUBLIC Eigen3::Eigen)
set_target_properties(hhr_spray PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(hhr_spray PRIVATE -Wall -Wextra)

# the Python binding (cmake/hhr.cmake)
hhr_python_extension(hhr_spray_ext SOURCES src/bindings.cpp LINK hhr_spray
                     WITHOUT "the planner's fast path is not built")
