// Mesh preparation (isotropic remeshing) and first-hit ray casting with CGAL.
// Pure library: no I/O besides the explicit read/write helpers, no globals.
#pragma once
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace hhr::mesh {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Mesh = CGAL::Surface_mesh<Point>;

struct EdgeStats {
  std::size_t faces = 0;
  double min_edge_m = 0, max_edge_m = 0, mean_edge_m = 0;
  double min_angle_deg = 0;  // smallest triangle angle: slivers show up here
  double area_m2 = 0;
  bool closed = false;
};

// Reads OFF/PLY/OBJ/STL into a triangle mesh; throws std::runtime_error naming the file.
Mesh read_mesh(const std::string& path);
void write_mesh(const std::string& path, const Mesh& mesh);

// Remeshes in place to triangles with edges near target_edge_m. Edges whose
// dihedral angle is sharper than sharp_angle_deg (the cube's edges) are split
// to length and kept as constraints so corners and creases stay where they are.
void remesh(Mesh& mesh, double target_edge_m, unsigned iterations = 3, double sharp_angle_deg = 60.0);

EdgeStats edge_stats(const Mesh& mesh);

// First-hit ray caster over an AABB tree of the mesh's faces (face index = order in the mesh).
class RayCaster {
 public:
  explicit RayCaster(const Mesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;
  // For ray i (origin o[3i..], direction d[3i..]): face[i] = hit face or -1, dist[i] = distance along d (|d| units).
  void cast(const double* o, const double* d, std::size_t n, int32_t* face, double* dist) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hhr::mesh
