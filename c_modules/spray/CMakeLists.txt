# The spray planner's hot loops (thesis ch. 6.2): face selection, the density map's
# kernels, edge weights, the DP solver and the first-segment simulation, as a pure C++
# library and its Python binding build/python/hhr_spray_ext*.so, which
# hhr.spray.planner imports (the numpy functions there are the reference).
add_library(hhr_spray STATIC src/spray_planner.cpp)
target_include_directories(hhr_spray PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_target_properties(hhr_spray PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(hhr_spray PRIVATE -Wall -Wextra)

# pybind11 from the project's .venv, as c_modules/octree does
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
  pybind11_add_module(hhr_spray_ext MODULE src/bindings.cpp)
  target_link_libraries(hhr_spray_ext PRIVATE hhr_spray)
  set_target_properties(hhr_spray_ext PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
else()
  message(WARNING "spray: no pybind11 in ${Python_EXECUTABLE}; the planner's fast path is not built "
                  "(run tools/setup.sh to install the pinned dependencies)")
endif()
