# The octree of line end points (thesis ch. 8.2.1-8.2.2): a pure C++ library and
# its Python binding, built as build/python/hhr_octree_ext*.so, which
# hhr.drawing.octree imports.
add_library(hhr_octree STATIC src/octree.cpp)
target_include_directories(hhr_octree PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_target_properties(hhr_octree PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(hhr_octree PRIVATE -Wall -Wextra)

# pybind11 comes from the project's .venv (py_modules/requirements.lock), and the
# module must be built for that interpreter.
if(NOT Python_EXECUTABLE AND EXISTS ${CMAKE_SOURCE_DIR}/.venv/bin/python)
  set(Python_EXECUTABLE ${CMAKE_SOURCE_DIR}/.venv/bin/python)
endif()
find_package(Python 3.11 COMPONENTS Interpreter Development.Module)
if(Python_FOUND)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import pybind11; print(pybind11.get_cmake_dir())"
                  OUTPUT_VARIABLE _pybind11_dir OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc ERROR_QUIET)
endif()
if(Python_FOUND AND _rc EQUAL 0)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED HINTS ${_pybind11_dir})
  pybind11_add_module(hhr_octree_ext MODULE src/bindings.cpp)
  target_link_libraries(hhr_octree_ext PRIVATE hhr_octree)
  set_target_properties(hhr_octree_ext PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
else()
  message(WARNING "octree: no pybind11 in ${Python_EXECUTABLE}; the Python binding is not built "
                  "(run tools/setup.sh to install the pinned dependencies)")
endif()
