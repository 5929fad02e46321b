# Helpers shared by the modules' CMakeLists (included once by the top level).

# --- pybind11 extensions -----------------------------------------------------
# pybind11 comes from the project's .venv (py_modules/requirements.lock), and an
# extension must be built for that interpreter. Found once here, so every module's
# extension is built (or skipped, with one warning each) the same way.
if(NOT Python_EXECUTABLE AND EXISTS ${CMAKE_SOURCE_DIR}/.venv/bin/python)
  set(Python_EXECUTABLE ${CMAKE_SOURCE_DIR}/.venv/bin/python)
endif()
find_package(Python 3.11 COMPONENTS Interpreter Development.Module)
set(HHR_PYBIND11 OFF)
if(Python_FOUND)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import pybind11; print(pybind11.get_cmake_dir())"
                  OUTPUT_VARIABLE _pybind11_dir OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc ERROR_QUIET)
  if(_rc EQUAL 0)
    set(PYBIND11_FINDPYTHON ON)
    find_package(pybind11 CONFIG REQUIRED HINTS ${_pybind11_dir})
    set(HHR_PYBIND11 ON)
  endif()
endif()

# hhr_python_extension(NAME SOURCES src... LINK lib... WITHOUT "what is missing then")
# builds build/python/NAME*.so, which the Python package imports.
function(hhr_python_extension name)
  cmake_parse_arguments(A "" "WITHOUT" "SOURCES;LINK" ${ARGN})
  if(NOT HHR_PYBIND11)
    message(WARNING "${name}: no pybind11 in ${Python_EXECUTABLE}; ${A_WITHOUT} "
                    "(run tools/setup.sh to install the pinned dependencies)")
    return()
  endif()
  pybind11_add_module(${name} MODULE ${A_SOURCES})
  target_link_libraries(${name} PRIVATE ${A_LINK})
  set_target_properties(${name} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
endfunction()

# --- unit tests under the sanitizers ----------------------------------------
# hhr_sanitized_gtest(NAME TEST test.cpp... LIBRARY_SOURCES src... INCLUDE dir...)
# compiles the library's own sources into the test with ASan/UBSan, so memory
# errors in the tree (not only in the test) fail the test.
function(hhr_sanitized_gtest name)
  cmake_parse_arguments(A "" "" "TEST;LIBRARY_SOURCES;INCLUDE" ${ARGN})
  add_executable(${name} ${A_TEST} ${A_LIBRARY_SOURCES})
  target_include_directories(${name} PRIVATE ${A_INCLUDE})
  target_link_libraries(${name} PRIVATE GTest::gtest_main)
  target_compile_options(${name} PRIVATE -Wall -Wextra -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(${name} PRIVATE -fsanitize=address,undefined)
  gtest_discover_tests(${name})
endfunction()
