// hhr-ik-bench: the measurements behind `make bench-ik` (bench/ik.sh).
//
//   hhr-ik-bench kin [--config FILE] [--n N] [--seed S] [--dump FILE]
//       solve timings (median per-call ns over batches of 1000), round trips
//       FK(IK(x)) over N random reachable targets plus targets on the planes
//       where joint angles coincide, and the workspace extent. One JSON line each.
//       --dump writes a CSV grid of delta IK status on two planes for the plot.
//   hhr-ik-bench bus [--n N] [--robot five_axis]
//       STATE_ROBOT published -> JOINT_CMD received latency over the LCM bus to a
//       running hhr-ik (ping-pong, one state in flight), p50/p99 in us.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "hhr/ee_target2_t.hpp"
#include "hhr/ik/config.hpp"
#include "hhr/joint_cmd2_t.hpp"
#include "hhr/process.hpp"
#include "hhr/process_status_t.hpp"
#include "hhr/state2_t.hpp"

using hhr::ik::DeltaKinematics;
using hhr::ik::DeltaStatus;
using hhr::ik::FiveAxisKinematics;
using Clock = std::chrono::steady_clock;

namespace {

volatile double g_sink;  // keeps the optimiser from dropping timed work

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// Baseline for delta_fk: the textbook elimination (subtract the sphere
// equations, solve two of the unknowns linearly in the third, then a quadratic),
// eliminating x and z in terms of y as the thesis's delta library does. The
// 2x2 determinant is (z1 - z0)(x1 - x2)-like, so it vanishes where two angles
// are equal (alpha2 = alpha3: the y = 0 plane) and the result degrades there;
// in float that is the anchor's 342 um. Written from the algebra for the
// comparison only; never used by hhr-ik.
template <typename T>
bool baseline_fk(const DeltaKinematics& dk, const double alpha_in[3], Eigen::Vector3d* out) {
  const auto& g = dk.geometry();
  const T la = T(g.upper_arm_m), lb = T(g.forearm_m), d = T(dk.base_radius_m() - dk.effector_radius_m());
  const T cphi[3] = {T(1), T(-0.5), T(-0.5)}, sphi[3] = {T(0), T(0.8660254037844386), T(-0.8660254037844386)};
  T x[3], y[3], z[3], w[3];
  for (int i = 0; i < 3; ++i) {
    const T a = T(alpha_in[i]);
    const T r = d + la * std::cos(a);
    x[i] = r * cphi[i]; y[i] = r * sphi[i]; z[i] = la * std::sin(a);
    w[i] = x[i] * x[i] + y[i] * y[i] + z[i] * z[i];
  }
  // 2 (C_j - C_0) . P = w_j - w_0 ->  [ax az][x z]^T = rhs - ay y
  const T a1x = 2 * (x[1] - x[0]), a1y = 2 * (y[1] - y[0]), a1z = 2 * (z[1] - z[0]), b1 = w[1] - w[0];
  const T a2x = 2 * (x[2] - x[0]), a2y = 2 * (y[2] - y[0]), a2z = 2 * (z[2] - z[0]), b2 = w[2] - w[0];
  const T det = a1x * a2z - a2x * a1z;
  if (det == T(0)) return false;
  // x = kx + mx y, z = kz + mz y
  const T kx = (b1 * a2z - b2 * a1z) / det, mx = (-a1y * a2z + a2y * a1z) / det;
  const T kz = (a1x * b2 - a2x * b1) / det, mz = (-a1x * a2y + a2x * a1y) / det;
  // |P - C_0|^2 = L_B^2 -> A y^2 + B y + C = 0
  const T ex = kx - x[0], ez = kz - z[0];
  const T A = mx * mx + 1 + mz * mz, B = 2 * (mx * ex - y[0] + mz * ez), C = ex * ex + y[0] * y[0] + ez * ez - lb * lb;
  const T disc = B * B - 4 * A * C;
  if (disc < 0) return false;
  // the root with the platform further from the base
  const T ya = (-B + std::sqrt(disc)) / (2 * A), yb = (-B - std::sqrt(disc)) / (2 * A);
  const T y_sol = (kz + mz * ya > kz + mz * yb) ? ya : yb;
  *out = Eigen::Vector3d(double(kx + mx * y_sol), double(y_sol), double(kz + mz * y_sol));
  return true;
}

struct Target {
  Eigen::Vector3d p_platform, tip, axis;
  double pitch, yaw;
};

// A random reachable target: platform uniform in the workspace sphere and
// accepted by the delta IK, pitch and yaw uniform in their ranges.
Target random_target(const FiveAxisKinematics& k, std::mt19937_64& rng, int64_t* rejected) {
  const auto& c = k.config();
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> up(c.tool.pitch_min_rad, c.tool.pitch_max_rad);
  std::uniform_real_distribution<double> uy(c.tool.yaw_min_rad, c.tool.yaw_max_rad);
  const double r = c.sphere.radius_m > 0 ? c.sphere.radius_m : 0.1;
  for (;;) {
    Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.squaredNorm() > 1.0) continue;
    Target t;
    t.p_platform = c.sphere.centre_m + r * d;
    double a[3], cond;
    if (k.delta().inverse(t.p_platform, a, &cond) != DeltaStatus::kOk) {
      ++*rejected;
      continue;
    }
    t.pitch = up(rng);
    t.yaw = uy(rng);
    double j[5] = {a[0], a[1], a[2], t.pitch, t.yaw};
    k.forward(j, &t.tip, &t.axis);
    return t;
  }
}

struct Errors {
  double pos = 0, rot = 0, joint = 0;
  int64_t n = 0, failed = 0;
  void add(const FiveAxisKinematics& k, const Target& t) {
    ++n;
    const hhr::ik::FiveAxisSolution s = k.solve_delta(t.tip, t.axis);
    Eigen::Vector3d tip, axis;
    if (s.status != hhr::ik::SolveStatus::kOk || !s.reachable || !k.forward(s.joints, &tip, &axis)) {
      ++failed;
      return;
    }
    pos = std::max(pos, (tip - t.tip).norm());
    rot = std::max(rot, std::atan2(axis.cross(t.axis).norm(), axis.dot(t.axis)));
    joint = std::max({joint, std::fabs(s.joints[3] - t.pitch), std::fabs(s.joints[4] - t.yaw)});
  }
};

std::string arg(int argc, char** argv, const char* name, const std::string& def) {
  for (int i = 1; i + 1 < argc; ++i)
    if (!std::strcmp(argv[i], name)) return argv[i + 1];
  return def;
}

int run_kin(int argc, char** argv) {
  const std::string cfg_path = arg(argc, argv, "--config", "config/robots/five_axis.toml");
  const long n = std::stol(arg(argc, argv, "--n", "1000000"));
  const uint64_t seed = std::stoull(arg(argc, argv, "--seed", "1"));
  const std::string dump = arg(argc, argv, "--dump", "");
  hhr::ik::FiveAxisFile f;
  try {
    f = hhr::ik::load_five_axis(cfg_path);
  } catch (const hhr::ik::ConfigError& e) {
    std::fprintf(stderr, "hhr-ik-bench: bad config: %s\n", e.what());
    return 1;
  }
  const FiveAxisKinematics k(f.kin);
  const DeltaKinematics& dk = k.delta();
  std::mt19937_64 rng(seed);
  int64_t rejected = 0;

  constexpr int kBatch = 1000;
  const long batches = std::max(1L, n / kBatch);
  std::vector<Target> tg(kBatch);
  std::vector<Eigen::Vector3d> tip_w(kBatch), axis_w(kBatch);
  std::vector<std::array<double, 3>> alphas(kBatch);
  std::vector<double> conds(kBatch);
  std::vector<double> t_full, t_ik, t_ikc, t_fk, t_bf, t_bd;
  double base_err = 0, base_plane_err = 0, base_err_d = 0, base_plane_err_d = 0, min_cond = 1.0;
  long base_failed = 0, base_plane_failed = 0;
  t_full.reserve(batches); t_ik.reserve(batches); t_ikc.reserve(batches); t_fk.reserve(batches);
  Errors err;
  double lo[5] = {1e9, 1e9, 1e9, 1e9, 1e9}, hi[5] = {-1e9, -1e9, -1e9, -1e9, -1e9};
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double sink = 0;
  for (long b = 0; b < batches; ++b) {
    // A random body pose per batch: the full solve includes the world -> delta transform.
    const Eigen::Vector3d body_p(u(rng), u(rng), 1.0 + 0.5 * u(rng));
    const Eigen::Quaterniond q = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized();
    const Eigen::Matrix3d R_wd = q.toRotationMatrix() * f.kin.T_body_delta.linear();
    const Eigen::Vector3d p_wd = body_p + q.toRotationMatrix() * f.kin.T_body_delta.translation();
    for (int i = 0; i < kBatch; ++i) {
      tg[i] = random_target(k, rng, &rejected);
      tip_w[i] = R_wd * tg[i].tip + p_wd;
      axis_w[i] = R_wd * tg[i].axis;
      const Eigen::Vector3d rel = tg[i].p_platform - f.kin.sphere.centre_m;
      for (int a = 0; a < 3; ++a) { lo[a] = std::min(lo[a], rel[a]); hi[a] = std::max(hi[a], rel[a]); }
      lo[3] = std::min(lo[3], tg[i].pitch); hi[3] = std::max(hi[3], tg[i].pitch);
      lo[4] = std::min(lo[4], tg[i].yaw); hi[4] = std::max(hi[4], tg[i].yaw);
    }
    auto t0 = Clock::now();
    for (int i = 0; i < kBatch; ++i) sink += k.solve_world(body_p, q, tip_w[i], axis_w[i]).joints[0];
    // (outside the timed loop) the lowest conditioning met in the workspace
    auto t1 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      dk.inverse(tg[i].p_platform, alphas[i].data());
      sink += alphas[i][0];
    }
    auto t2 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      double a[3], c;
      dk.inverse(tg[i].p_platform, a, &c);
      sink += c;
      conds[i] = c;
    }
    auto t3 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      Eigen::Vector3d p;
      dk.forward(alphas[i].data(), &p);
      sink += p.x();
    }
    auto t4 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      baseline_fk<float>(dk, alphas[i].data(), &p);
      sink += p.x();
    }
    auto t5 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      baseline_fk<double>(dk, alphas[i].data(), &p);
      sink += p.x();
    }
    auto t6 = Clock::now();
    for (int i = 0; i < kBatch; ++i) {
      Eigen::Vector3d p;
      if (baseline_fk<float>(dk, alphas[i].data(), &p)) base_err = std::max(base_err, (p - tg[i].p_platform).norm());
      else ++base_failed;
      if (baseline_fk<double>(dk, alphas[i].data(), &p)) base_err_d = std::max(base_err_d, (p - tg[i].p_platform).norm());
    }
    auto ns = [](auto a, auto b) { return std::chrono::duration<double, std::nano>(b - a).count() / kBatch; };
    t_full.push_back(ns(t0, t1));
    t_ik.push_back(ns(t1, t2));
    t_ikc.push_back(ns(t2, t3));
    t_fk.push_back(ns(t3, t4));
    t_bf.push_back(ns(t4, t5));
    t_bd.push_back(ns(t5, t6));
    for (int i = 0; i < kBatch; ++i) {
      err.add(k, tg[i]);
      min_cond = std::min(min_cond, conds[i]);
    }
  }
  g_sink = sink;

  // The planes where two joint angles coincide (azimuth 0 [a2 = a3], +-60 deg
  // [a1 = a3, a1 = a2]) and the axis where all three do, inside the sphere.
  Errors planes;
  {
    std::uniform_real_distribution<double> up(f.kin.tool.pitch_min_rad, f.kin.tool.pitch_max_rad);
    std::uniform_real_distribution<double> uy(f.kin.tool.yaw_min_rad, f.kin.tool.yaw_max_rad);
    const double R = f.kin.sphere.radius_m > 0 ? f.kin.sphere.radius_m : 0.1;
    const long m = std::max(1000L, n / 10);
    for (long i = 0; i < m; ++i) {
      const double az = (i % 4 == 3) ? 0.0 : (i % 4 - 1) * M_PI / 3.0;  // -60, 0, +60 deg planes; every 4th on the axis
      const double s = u(rng) * R, z = u(rng) * R;
      Eigen::Vector3d p = f.kin.sphere.centre_m + Eigen::Vector3d(s * std::cos(az), s * std::sin(az), z);
      if (i % 4 == 3) p = f.kin.sphere.centre_m + Eigen::Vector3d(0, 0, z);
      if (s * s + z * z > R * R) continue;  // only the workspace (outside it the target is clamped)
      double a[3], c;
      if (dk.inverse(p, a, &c) != DeltaStatus::kOk) continue;
      Target t;
      t.p_platform = p;
      t.pitch = up(rng);
      t.yaw = uy(rng);
      double j[5] = {a[0], a[1], a[2], t.pitch, t.yaw};
      k.forward(j, &t.tip, &t.axis);
      planes.add(k, t);
      Eigen::Vector3d pb;
      if (baseline_fk<float>(dk, a, &pb)) base_plane_err = std::max(base_plane_err, (pb - p).norm());
      else ++base_plane_failed;
      if (baseline_fk<double>(dk, a, &pb)) base_plane_err_d = std::max(base_plane_err_d, (pb - p).norm());
    }
  }

  std::printf("{\"bench\":\"ik\",\"case\":\"five_axis_full\",\"solve_ns\":%.1f,\"targets\":%ld,\"target_ns\":300}\n",
              median(t_full), batches * kBatch);
  std::printf("{\"bench\":\"ik\",\"case\":\"delta_ik\",\"solve_ns\":%.1f,\"with_conditioning_ns\":%.1f,\"target_ns\":100}\n",
              median(t_ik), median(t_ikc));
  std::printf("{\"bench\":\"ik\",\"case\":\"delta_fk\",\"solve_ns\":%.1f,\"target_ns\":150,"
              "\"baseline_elimination_float_ns\":%.1f,\"baseline_elimination_double_ns\":%.1f,"
              "\"baseline_float_max_err_m\":%.3g,\"baseline_float_planes_max_err_m\":%.3g,"
              "\"baseline_double_max_err_m\":%.3g,\"baseline_double_planes_max_err_m\":%.3g,"
              "\"baseline_singular_on_planes\":%ld,\"baseline_singular_elsewhere\":%ld}\n",
              median(t_fk), median(t_bf), median(t_bd), base_err, base_plane_err, base_err_d, base_plane_err_d,
              base_plane_failed, base_failed);
  std::printf("{\"bench\":\"ik\",\"case\":\"roundtrip\",\"max_pos_err_m\":%.3g,\"max_rot_err_rad\":%.3g,"
              "\"targets\":%ld,\"failed\":%ld,\"planes_max_pos_err_m\":%.3g,\"planes_max_rot_err_rad\":%.3g,"
              "\"planes_targets\":%ld,\"planes_failed\":%ld}\n",
              std::max(err.pos, planes.pos), std::max(err.rot, planes.rot), err.n, err.failed, planes.pos, planes.rot,
              planes.n, planes.failed);

  // Extent of the region the delta's own limits allow, along each axis of D
  // through the workspace centre (no sphere): shows the sphere's margin.
  double jl[6];
  for (int a = 0; a < 6; ++a) {
    Eigen::Vector3d dir = Eigen::Vector3d::Zero();
    dir[a / 2] = (a % 2) ? 1.0 : -1.0;
    double lo_t = 0, hi_t = 0.3;
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (lo_t + hi_t);
      double al[3], c;
      (dk.inverse(f.kin.sphere.centre_m + mid * dir, al, &c) == DeltaStatus::kOk ? lo_t : hi_t) = mid;
    }
    jl[a] = (a % 2 ? 1 : -1) * lo_t * 1e3;
  }
  std::printf("{\"bench\":\"ik\",\"case\":\"workspace\",\"x_mm\":[%.1f,%.1f],\"y_mm\":[%.1f,%.1f],\"z_mm\":[%.1f,%.1f],"
              "\"pitch_rad\":[%.3f,%.3f],\"yaw_rad\":[%.3f,%.3f],\"min_conditioning\":%.3f,\"frame\":\"delta D, platform relative to the "
              "workspace centre\",\"sphere_rejected\":%ld,\"joint_limit_x_mm\":[%.1f,%.1f],"
              "\"joint_limit_y_mm\":[%.1f,%.1f],\"joint_limit_z_mm\":[%.1f,%.1f]}\n",
              lo[0] * 1e3, hi[0] * 1e3, lo[1] * 1e3, hi[1] * 1e3, lo[2] * 1e3, hi[2] * 1e3, lo[3], hi[3], lo[4], hi[4], min_cond,
              static_cast<long>(rejected), jl[0], jl[1], jl[2], jl[3], jl[4], jl[5]);

  if (!dump.empty()) {
    // Delta IK status on the planes y = 0 (x-z) and x = 0 (y-z) of D, 1 mm grid.
    std::ofstream out(dump);
    out << "plane,u_m,z_m,status,conditioning\n";
    for (int plane = 0; plane < 2; ++plane)
      for (int iu = -150; iu <= 150; ++iu)
        for (int iz = 0; iz <= 300; ++iz) {
          const double uu = iu * 1e-3, zz = iz * 1e-3;
          const Eigen::Vector3d p = plane == 0 ? Eigen::Vector3d(uu, 0, zz) : Eigen::Vector3d(0, uu, zz);
          double a[3], c;
          const DeltaStatus st = dk.inverse(p, a, &c);
          out << (plane == 0 ? "xz" : "yz") << ',' << uu << ',' << zz << ',' << static_cast<int>(st) << ',' << c
              << '\n';
        }
  }
  return err.failed || planes.failed ? 3 : 0;
}

int run_bus(int argc, char** argv) {
  const long n = std::stol(arg(argc, argv, "--n", "5000"));
  const std::string robot = arg(argc, argv, "--robot", "five_axis");
  lcm::LCM lcm(hhr::lcm_url(arg(argc, argv, "--lcm-url", "")));
  if (!lcm.good()) {
    std::fprintf(stderr, "hhr-ik-bench: cannot open LCM\n");
    return 1;
  }
  int64_t want = -1;
  bool got = false;
  std::pair<int64_t*, bool*> ctx(&want, &got);
  auto sub = lcm.subscribeFunction(
      "JOINT_CMD",
      +[](const lcm::ReceiveBuffer*, const std::string&, const hhr::joint_cmd2_t* m, std::pair<int64_t*, bool*>* ctx) {
        if (m->utime == *ctx->first) *ctx->second = true;
      },
      &ctx);
  (void)sub;
  // hhr-ik's own receipt -> publish time, from its RIG_STATUS counters: one
  // p50/p99 per report (each over the last second of bus time, 1000 states);
  // the medians over the reports of the timed run (not the warm-up).
  const int64_t base = 1000000;
  struct ProcLat {
    int64_t from_us, to_us;
    std::vector<int64_t> p50, p99;
  } proc{base + 1000, base + 1000 + (n - 1) * 1000, {}, {}};
  lcm.subscribeFunction(
      "RIG_STATUS",
      +[](const lcm::ReceiveBuffer*, const std::string&, const hhr::process_status_t* m, ProcLat* out) {
        if (m->process != "hhr-ik" || m->utime <= out->from_us || m->utime > out->to_us) return;
        for (int i = 0; i < m->n_counters; ++i) {
          if (m->counter_name[i] == "latency_p50_us") out->p50.push_back(m->counter_value[i]);
          if (m->counter_name[i] == "latency_p99_us") out->p99.push_back(m->counter_value[i]);
        }
      },
      &proc);
  hhr::ee_target2_t t{};
  t.utime = 1;
  // Five-axis: a point ahead of the body, inside the workspace for the identity pose below.
  t.pos[0] = robot == "five_axis" ? 0.22 : 0.08;
  t.pos[1] = 0.0;
  t.pos[2] = robot == "five_axis" ? -0.02 : 0.01;
  t.axis[0] = 1.0;
  t.tool_on = true;
  hhr::state2_t s{};
  s.quat[0] = 1.0;
  s.status = hhr::state2_t::STATUS_OK;
  std::vector<double> lat;
  long lost = 0;
  // Warm-up: make sure hhr-ik is up and has the target.
  for (int i = 0; i < 500 && !got; ++i) {  // up to 10 s: a loaded machine starts hhr-ik slowly
    lcm.publish("EE_TARGET", &t);
    s.utime = want = base + i;
    lcm.publish("STATE_ROBOT", &s);
    lcm.handleTimeout(20);
  }
  if (!got) {
    std::fprintf(stderr, "hhr-ik-bench: no JOINT_CMD from hhr-ik\n");
    return 1;
  }
  lcm.publish("EE_TARGET", &t);
  for (long i = 0; i < n; ++i) {
    got = false;
    s.utime = want = base + 1000 + i * 1000;  // 1 kHz of bus time
    s.pos[1] = 0.01 * std::sin(i * 1e-2);     // the body moves a little
    const auto t0 = Clock::now();
    lcm.publish("STATE_ROBOT", &s);
    while (!got) {
      if (lcm.handleTimeout(50) <= 0) break;
    }
    const auto t1 = Clock::now();
    if (!got) {
      ++lost;
      continue;
    }
    lat.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    std::this_thread::sleep_for(std::chrono::microseconds(300));
  }
  for (int i = 0; i < 20; ++i) lcm.handleTimeout(10);  // the last report
  auto median = [](std::vector<int64_t> v) {
    if (v.empty()) return -1.0;
    std::sort(v.begin(), v.end());
    return static_cast<double>(v[v.size() / 2]);
  };
  std::sort(lat.begin(), lat.end());
  auto pct = [&](double q) { return lat.empty() ? 0.0 : lat[std::min(lat.size() - 1, size_t(q * (lat.size() - 1) + 0.5))]; };
  std::printf("{\"bench\":\"ik\",\"case\":\"bus_latency\",\"p50_us\":%.1f,\"p99_us\":%.1f,\"max_us\":%.1f,\"samples\":%zu,"
              "\"lost\":%ld,\"robot\":\"%s\",\"target_p99_us\":200,\"process_p50_us\":%.1f,\"process_p99_us\":%.1f,"
              "\"process_reports\":%zu}\n",
              pct(0.5), pct(0.99), lat.empty() ? 0.0 : lat.back(), lat.size(), lost, robot.c_str(),
              median(proc.p50), median(proc.p99), proc.p50.size());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::puts(
        "usage: hhr-ik-bench kin [--config FILE] [--n N] [--seed S] [--dump CSV]\n"
        "       hhr-ik-bench bus [--n N] [--robot five_axis|single_axis] [--lcm-url URL]\n"
        "kin: IK/FK timings, round trips and workspace extent (JSON lines).\n"
        "bus: STATE_ROBOT -> JOINT_CMD latency through a running hhr-ik (JSON line).");
    return argc < 2 ? 2 : 0;
  }
  if (!std::strcmp(argv[1], "kin")) return run_kin(argc, argv);
  if (!std::strcmp(argv[1], "bus")) return run_bus(argc, argv);
  std::fprintf(stderr, "hhr-ik-bench: unknown mode '%s' (see --help)\n", argv[1]);
  return 2;
}
