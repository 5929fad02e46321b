cmake_minimum_required(VERSION 3.20)
project(hhr LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_C_STANDARD 11)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Every program lands in build/bin, which the rig runner and benches put on PATH.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# LCM comes from the lcm wheel in .venv (the Makefile passes lcm_DIR). Its
# static target names GLib2::glib without defining it, so define it first.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GLIB2 REQUIRED IMPORTED_TARGET GLOBAL glib-2.0)
add_library(GLib2::glib ALIAS PkgConfig::GLIB2)
find_package(lcm REQUIRED)
include(${lcm_DIR}/lcmUtilities.cmake)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
enable_testing()
include(GoogleTest)
include(${CMAKE_SOURCE_DIR}/cmake/hhr.cmake)

# --- message bindings, generated at build time, never committed -------------
add_subdirectory(lcmtypes)

# --- C/C++ modules and their tests: every folder with a CMakeLists.txt ------
# CONFIGURE_DEPENDS: a new module folder is picked up by the next build.
file(GLOB _module_lists CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/c_modules/*/CMakeLists.txt)
list(SORT _module_lists)
# common first: the other modules link its glue
foreach(_list ${_module_lists})
  get_filename_component(_dir ${_list} DIRECTORY)
  add_subdirectory(${_dir})
endforeach()
if(EXISTS ${CMAKE_SOURCE_DIR}/firmware/CMakeLists.txt)
  add_subdirectory(firmware)
endif()
file(GLOB_RECURSE _test_lists CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*/CMakeLists.txt)
foreach(_list ${_test_lists})
  get_filename_component(_dir ${_list} DIRECTORY)
  file(RELATIVE_PATH _rel ${CMAKE_SOURCE_DIR} ${_dir})
  add_subdirectory(${_dir} ${CMAKE_BINARY_DIR}/${_rel})
endforeach()
