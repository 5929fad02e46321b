# The octree of line end points (thesis ch. 8.2.1-8.2.2): a pure C++ library and
# its Python binding, built as build/python/hhr_octree_ext*.so, which
# hhr.drawing.octree imports.
add_library(hhr_octree STATIC src/octree.cpp)
target_include_directories(hhr_octree PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_target_properties(hhr_octree PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(hhr_octree PRIVATE -Wall -Wextra)

# the Python binding (cmake/hhr.cmake)
hhr_python_extension(hhr_octree_ext SOURCES src/bindings.cpp LINK hhr_octree
                     WITHOUT "the Python binding is not built")
