# Mesh preparation and ray casting with CGAL (Debian libcgal-dev, header-only).
# hhr-remesh: isotropic remeshing to even triangles (the spray planner's paint
#   cells are the faces, so slivers would make uneven, noisy cells; ch. 6.2.2).
# hhr-raycast-cgal: CGAL AABB-tree ray caster, benchmarked against Embree.
find_package(CGAL QUIET)
if(NOT CGAL_FOUND)
  message(WARNING "CGAL not found (apt install libcgal-dev): hhr-remesh not built")
  return()
endif()
add_library(hhr_mesh STATIC src/mesh_tools.cpp)
target_include_directories(hhr_mesh PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hhr_mesh PUBLIC CGAL::CGAL)
target_compile_options(hhr_mesh PRIVATE -Wall -Wextra)

add_executable(hhr-remesh src/remesh_main.cpp)
target_link_libraries(hhr-remesh PRIVATE hhr_mesh)
add_executable(hhr-raycast-cgal src/raycast_main.cpp)
target_link_libraries(hhr-raycast-cgal PRIVATE hhr_mesh)
