# Bindings for C, C++, Python and Java from every lcmtypes/*.lcm file.
# Generated into ${CMAKE_BINARY_DIR}/lcmtypes; the Python package `hhr` finds
# its message modules there (py_modules/hhr/__init__.py).
file(GLOB HHR_LCM_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.lcm)
set(HHR_LCMTYPES_DIR ${CMAKE_BINARY_DIR}/lcmtypes)
lcm_wrap_types(
  C_HEADERS hhr_c_headers C_SOURCES hhr_c_sources
  CPP_HEADERS hhr_cpp_headers
  PYTHON_SOURCES hhr_python_sources
  JAVA_SOURCES hhr_java_sources
  DESTINATION ${HHR_LCMTYPES_DIR}
  ${HHR_LCM_FILES})

lcm_add_library(hhr_lcmtypes_c C STATIC ${hhr_c_sources} ${hhr_c_headers})
target_include_directories(hhr_lcmtypes_c PUBLIC ${HHR_LCMTYPES_DIR})
set_target_properties(hhr_lcmtypes_c PROPERTIES POSITION_INDEPENDENT_CODE ON)

lcm_add_library(hhr_lcmtypes_cpp CPP ${hhr_cpp_headers})
target_include_directories(hhr_lcmtypes_cpp INTERFACE ${HHR_LCMTYPES_DIR})

add_custom_target(hhr_lcmtypes_python ALL DEPENDS ${hhr_python_sources})

# Java bindings: only so `make spy` can show hhr types in lcm-spy.
find_package(Java COMPONENTS Development)
if(Java_FOUND AND TARGET lcm-java)
  include(UseJava)
  get_target_property(_lcm_jar lcm-java JAR_FILE)
  add_jar(hhr_lcmtypes_jar SOURCES ${hhr_java_sources} INCLUDE_JARS ${_lcm_jar}
          OUTPUT_NAME hhr_lcmtypes OUTPUT_DIR ${CMAKE_BINARY_DIR}/java)
endif()

# procman's wire types (procman_lcm/), Python only: hhr reads PM_INFO and PM_OUTPUT.
file(GLOB PROCMAN_LCM_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/procman_lcm/*.lcm)
lcm_wrap_types(PYTHON_SOURCES procman_python_sources DESTINATION ${HHR_LCMTYPES_DIR} ${PROCMAN_LCM_FILES})
add_custom_target(procman_lcmtypes_python ALL DEPENDS ${procman_python_sources})
