// hhr-remesh IN OUT --edge M [--iterations N] [--sharp DEG]
// Isotropic remeshing with CGAL; prints the result's edge statistics as one JSON line.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

#include "hhr/mesh/mesh_tools.hpp"

static void usage(FILE* f) {
  std::fprintf(f,
               "usage: hhr-remesh IN OUT --edge METRES [--iterations N] [--sharp DEGREES]\n"
               "Remesh a triangle mesh (OFF/PLY/OBJ/STL) to even triangles with CGAL's\n"
               "isotropic remeshing, keeping edges sharper than --sharp (default 60) as creases.\n"
               "Prints {faces, min/mean/max edge, min angle, area, closed} as JSON.\n");
}

int main(int argc, char** argv) {
  std::string in, out;
  double edge = -1, sharp = 60;
  long iters = 3;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto value = [&](const char* name) -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "hhr-remesh: %s needs a value\n", name);
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "-h" || a == "--help") { usage(stdout); return 0; }
    else if (a == "--edge") edge = std::atof(value("--edge"));
    else if (a == "--iterations") iters = std::atol(value("--iterations"));
    else if (a == "--sharp") sharp = std::atof(value("--sharp"));
    else if (in.empty()) in = a;
    else if (out.empty()) out = a;
    else { std::fprintf(stderr, "hhr-remesh: unexpected argument %s\n", a.c_str()); return 2; }
  }
  if (in.empty() || out.empty() || !(edge > 0) || iters < 1 || iters > 100) {
    std::fprintf(stderr, "hhr-remesh: need IN, OUT, --edge > 0 and 1 <= --iterations <= 100\n");
    usage(stderr);
    return 2;
  }
  try {
    auto mesh = hhr::mesh::read_mesh(in);
    hhr::mesh::remesh(mesh, edge, static_cast<unsigned>(iters), sharp);
    hhr::mesh::write_mesh(out, mesh);
    auto s = hhr::mesh::edge_stats(mesh);
    std::printf("{\"faces\":%zu,\"min_edge_m\":%.6g,\"mean_edge_m\":%.6g,\"max_edge_m\":%.6g,"
                "\"min_angle_deg\":%.4g,\"area_m2\":%.8g,\"closed\":%s}\n",
                s.faces, s.min_edge_m, s.mean_edge_m, s.max_edge_m, s.min_angle_deg, s.area_m2,
                s.closed ? "true" : "false");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hhr-remesh: %s\n", e.what());
    return 1;
  }
  return 0;
}
