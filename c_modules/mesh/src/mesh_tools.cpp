#include "hhr/mesh/mesh_tools.hpp"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Polygon_mesh_processing/detect_features.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Polygon_mesh_processing/triangulate_faces.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/boost/graph/helpers.h>
#include <CGAL/Polygon_mesh_processing/IO/polygon_mesh_io.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace PMP = CGAL::Polygon_mesh_processing;

namespace hhr::mesh {

Mesh read_mesh(const std::string& path) {
  Mesh m;
  if (!CGAL::IO::read_polygon_mesh(path, m) || m.number_of_faces() == 0)
    throw std::runtime_error(path + ": cannot read a polygon mesh (OFF/PLY/OBJ/STL)");
  if (!CGAL::is_triangle_mesh(m)) PMP::triangulate_faces(m);
  return m;
}

void write_mesh(const std::string& path, const Mesh& mesh) {
  if (!CGAL::IO::write_polygon_mesh(path, mesh, CGAL::parameters::stream_precision(17)))
    throw std::runtime_error(path + ": cannot write mesh");
}

void remesh(Mesh& mesh, double target_edge_m, unsigned iterations, double sharp_angle_deg) {
  if (!(target_edge_m > 0)) throw std::invalid_argument("target edge length must be > 0");
  auto ecm = mesh.add_property_map<Mesh::Edge_index, bool>("e:sharp", false).first;
  PMP::detect_sharp_edges(mesh, sharp_angle_deg, ecm);
  for (auto e : mesh.edges())
    if (CGAL::is_border(e, mesh)) put(ecm, e, true);
  std::vector<Mesh::Edge_index> sharp;
  for (auto e : mesh.edges())
    if (get(ecm, e)) sharp.push_back(e);
  // Constrained edges must already be short to be protected (CGAL's remesh.h precondition).
  PMP::split_long_edges(sharp, target_edge_m, mesh, CGAL::parameters::edge_is_constrained_map(ecm));
  PMP::isotropic_remeshing(faces(mesh), target_edge_m, mesh,
                           CGAL::parameters::number_of_iterations(iterations)
                               .edge_is_constrained_map(ecm)
                               .protect_constraints(true));
  mesh.collect_garbage();
  mesh.remove_property_map(ecm);
}

EdgeStats edge_stats(const Mesh& mesh) {
  EdgeStats s;
  s.faces = mesh.number_of_faces();
  s.min_edge_m = std::numeric_limits<double>::infinity();
  double sum = 0;
  std::size_t n = 0;
  for (auto e : mesh.edges()) {
    double l = PMP::edge_length(e, mesh);
    s.min_edge_m = std::min(s.min_edge_m, l);
    s.max_edge_m = std::max(s.max_edge_m, l);
    sum += l;
    ++n;
  }
  s.mean_edge_m = n ? sum / n : 0;
  s.min_angle_deg = 180;
  for (auto f : mesh.faces()) {
    auto h = mesh.halfedge(f);
    Point p[3] = {mesh.point(mesh.source(h)), mesh.point(mesh.target(h)),
                  mesh.point(mesh.target(mesh.next(h)))};
    for (int i = 0; i < 3; ++i) {
      auto a = p[(i + 1) % 3] - p[i], b = p[(i + 2) % 3] - p[i];
      double c = a * b / std::sqrt(a.squared_length() * b.squared_length());
      s.min_angle_deg = std::min(s.min_angle_deg, std::acos(std::clamp(c, -1.0, 1.0)) * 180 / M_PI);
    }
  }
  s.area_m2 = PMP::area(mesh);
  s.closed = CGAL::is_closed(mesh);
  return s;
}

struct RayCaster::Impl {
  using Primitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
  using Traits = CGAL::AABB_traits<Kernel, Primitive>;
  using Tree = CGAL::AABB_tree<Traits>;
  explicit Impl(const Mesh& m) : mesh(m), tree(faces(mesh).first, faces(mesh).second, mesh) {
    tree.accelerate_distance_queries();
  }
  const Mesh& mesh;
  Tree tree;
};

RayCaster::RayCaster(const Mesh& mesh) : impl_(std::make_unique<Impl>(mesh)) {}
RayCaster::~RayCaster() = default;

void RayCaster::cast(const double* o, const double* d, std::size_t n, int32_t* face, double* dist) const {
  for (std::size_t i = 0; i < n; ++i) {
    Point org(o[3 * i], o[3 * i + 1], o[3 * i + 2]);
    Kernel::Vector_3 dir(d[3 * i], d[3 * i + 1], d[3 * i + 2]);
    Kernel::Ray_3 ray(org, dir);
    auto hit = impl_->tree.first_intersection(ray);
    face[i] = -1;
    dist[i] = std::numeric_limits<double>::infinity();
    if (!hit) continue;
    if (const Point* p = boost::get<Point>(&hit->first)) {
      face[i] = static_cast<int32_t>(hit->second.idx());
      dist[i] = std::sqrt(CGAL::squared_distance(org, *p) / dir.squared_length());
    }
  }
}

}  // namespace hhr::mesh
