// hhr-raycast-cgal MESH RAYS OUT [--repeats N]
// Casts rays (RAYS: float64 little-endian, 6 per ray: origin xyz, direction xyz)
// into MESH with CGAL's AABB tree; writes OUT: int32 face per ray (-1 = miss)
// then float64 distance per ray. Prints build and cast timing as one JSON line
// (median over repeats), for the Embree-vs-CGAL comparison in bench/spray.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>
#include <vector>

#include "hhr/mesh/mesh_tools.hpp"

int main(int argc, char** argv) {
  std::vector<std::string> pos;
  long repeats = 3;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::printf("usage: hhr-raycast-cgal MESH RAYS OUT [--repeats N]\n"
                  "First-hit ray casting with CGAL's AABB tree (see bench/spray).\n"
                  "RAYS: float64 x6 per ray (origin, direction); OUT: int32 face ids, then float64 distances.\n");
      return 0;
    }
    if (a == "--repeats" && i + 1 < argc) repeats = std::atol(argv[++i]);
    else pos.push_back(a);
  }
  if (pos.size() != 3 || repeats < 1) {
    std::fprintf(stderr, "hhr-raycast-cgal: need MESH RAYS OUT (see --help)\n");
    return 2;
  }
  try {
    auto mesh = hhr::mesh::read_mesh(pos[0]);
    std::ifstream f(pos[1], std::ios::binary | std::ios::ate);
    if (!f) throw std::runtime_error(pos[1] + ": cannot open");
    std::size_t bytes = f.tellg();
    if (bytes % 48) throw std::runtime_error(pos[1] + ": size is not a multiple of 48 bytes (6 float64 per ray)");
    std::size_t n = bytes / 48;
    std::vector<double> raw(n * 6), o(n * 3), d(n * 3);
    f.seekg(0);
    f.read(reinterpret_cast<char*>(raw.data()), bytes);
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) { o[3 * i + k] = raw[6 * i + k]; d[3 * i + k] = raw[6 * i + 3 + k]; }
    using clk = std::chrono::steady_clock;
    auto t0 = clk::now();
    hhr::mesh::RayCaster caster(mesh);
    double build_ms = std::chrono::duration<double, std::milli>(clk::now() - t0).count();
    std::vector<int32_t> face(n);
    std::vector<double> dist(n);
    std::vector<double> times;
    for (long r = 0; r < repeats; ++r) {
      auto t1 = clk::now();
      caster.cast(o.data(), d.data(), n, face.data(), dist.data());
      times.push_back(std::chrono::duration<double>(clk::now() - t1).count());
    }
    std::sort(times.begin(), times.end());
    double cast_s = times[times.size() / 2];
    std::ofstream out(pos[2], std::ios::binary);
    out.write(reinterpret_cast<const char*>(face.data()), n * sizeof(int32_t));
    out.write(reinterpret_cast<const char*>(dist.data()), n * sizeof(double));
    std::printf("{\"caster\":\"cgal-aabb\",\"rays\":%zu,\"build_ms\":%.3f,\"cast_ms\":%.3f,\"rays_per_s\":%.0f}\n",
                n, build_ms, cast_s * 1e3, n / cast_s);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hhr-raycast-cgal: %s\n", e.what());
    return 1;
  }
  return 0;
}
