// CGAL remeshing and the AABB ray caster against analytic geometry.
#include <gtest/gtest.h>

#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/compute_normal.h>
#include <CGAL/Polygon_mesh_processing/triangulate_faces.h>
#include <CGAL/boost/graph/generators.h>

#include <cmath>
#include <vector>

#include "hhr/mesh/mesh_tools.hpp"

using hhr::mesh::Mesh;
using hhr::mesh::Point;

static Mesh unit_cube(double side) {
  Mesh m;
  CGAL::make_hexahedron(Point(0, 0, 0), Point(side, 0, 0), Point(side, side, 0), Point(0, side, 0),
                        Point(0, side, side), Point(0, 0, side), Point(side, 0, side), Point(side, side, side), m);
  CGAL::Polygon_mesh_processing::triangulate_faces(m);
  return m;
}

TEST(Remesh, GivenCubeWhenRemeshedThenEvenClosedAndSameArea) {
  Mesh dut = unit_cube(0.06);
  hhr::mesh::remesh(dut, 0.004);
  auto s = hhr::mesh::edge_stats(dut);
  EXPECT_TRUE(s.closed);
  EXPECT_GT(s.faces, 1000u);
  EXPECT_NEAR(s.area_m2, 6 * 0.06 * 0.06, 1e-9);
  EXPECT_GT(s.min_angle_deg, 15.0);          // no slivers
  EXPECT_LT(s.max_edge_m, 0.004 * 1.6);      // 4/3 after splitting, a little more after smoothing
  EXPECT_NEAR(s.mean_edge_m, 0.004, 0.0015);
}

TEST(Remesh, RejectsNonPositiveEdge) {
  Mesh dut = unit_cube(1);
  EXPECT_THROW(hhr::mesh::remesh(dut, 0.0), std::invalid_argument);
}

TEST(RayCaster, GivenCubeWhenRaysAlongXThenHitNearFaceAtAnalyticDistance) {
  Mesh m = unit_cube(1.0);
  hhr::mesh::remesh(m, 0.1);
  hhr::mesh::RayCaster dut(m);
  std::vector<double> o, d;
  for (int i = 0; i < 50; ++i) {
    double y = 0.01 + 0.98 * i / 49.0, z = 0.99 - 0.98 * i / 49.0;
    o.insert(o.end(), {-2.0, y, z});
    d.insert(d.end(), {2.0, 0.0, 0.0});      // |d| = 2: distance comes back in units of |d|
  }
  o.insert(o.end(), {-2.0, 5.0, 5.0});       // passes beside the cube
  d.insert(d.end(), {1.0, 0.0, 0.0});
  const std::size_t n = o.size() / 3;
  std::vector<int32_t> face(n);
  std::vector<double> dist(n);
  dut.cast(o.data(), d.data(), n, face.data(), dist.data());
  for (std::size_t i = 0; i + 1 < n; ++i) {
    ASSERT_GE(face[i], 0) << i;
    EXPECT_NEAR(dist[i], 1.0, 1e-9) << i;    // x = -2 + 2 t = 0
    auto f = Mesh::Face_index(face[i]);
    auto nrm = CGAL::Polygon_mesh_processing::compute_face_normal(f, m);
    EXPECT_NEAR(nrm.x(), -1.0, 1e-9);        // the face it reports is on the x = 0 side
  }
  EXPECT_EQ(face[n - 1], -1);
  EXPECT_TRUE(std::isinf(dist[n - 1]));
}
