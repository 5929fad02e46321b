// hhr-eskf-bench: accuracy and cost of the ESKF's delay methods on synthetic
// hand-held motion (no LCM). Prints one JSON line per method x scenario.
//
// Errors are against ground truth and against the same filter fed the same
// data with zero latency (each pose fused exactly at its true capture time:
// the thesis's Table 3.2 reference). Timings are medians over repeats, on one
// pinned core, of per-call times with the clock's own overhead subtracted.
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "hhr/eskf/filter.hpp"
#include "hhr/eskf/sim.hpp"

using namespace hhr::eskf;
using Clock = std::chrono::steady_clock;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double clock_overhead_ns() {
  std::vector<double> d;
  for (int i = 0; i < 20001; ++i) {
    const auto a = Clock::now();
    const auto b = Clock::now();
    d.push_back(std::chrono::duration<double, std::nano>(b - a).count());
  }
  return median(d);
}

struct Run {
  std::vector<Vec3> pos;       // head position after each IMU sample
  std::vector<Quat> quat;
  double predict_ns = 0, update_ns = 0, replay_update_ns = NAN;
  double final_tau = 0;
  Counters counters;
};

// One pass over the recording; per-call timings of add_imu (prediction only,
// or containing a fusion: zero-latency poses are fused inside add_imu) and add_mocap.
Run run_once(const Config& cfg, const sim::Recording& rec, const std::vector<sim::Delivery>& plan, bool keep,
             double overhead) {
  Filter f(cfg);
  Run r;
  if (keep) {
    r.pos.resize(rec.imu.size());
    r.quat.resize(rec.imu.size());
  }
  std::vector<double> pred, upd, repl;
  pred.reserve(rec.imu.size());
  upd.reserve(rec.mocap.size());
  for (const sim::Delivery& d : plan) {
    const int64_t before = f.counters().mocap_fused + f.counters().mocap_gated;
    const bool was_init = f.initialised();
    const auto a = Clock::now();
    if (d.is_imu)
      f.add_imu(rec.imu[d.imu_index].s);
    else
      f.add_mocap(d.m);
    const auto b = Clock::now();
    const double ns = std::chrono::duration<double, std::nano>(b - a).count() - overhead;
    const bool fused = f.counters().mocap_fused + f.counters().mocap_gated != before;
    if (was_init && f.initialised()) {
      if (fused) {
        upd.push_back(ns);
        if (!d.is_imu && cfg.delay == DelayMethod::Replay) repl.push_back(ns);
      } else if (d.is_imu) {
        pred.push_back(ns);
      }
    }
    if (d.is_imu && keep) {
      r.pos[d.imu_index] = f.state().p;
      r.quat[d.imu_index] = f.state().q;
    }
  }
  // Medians: robust to the process being descheduled on a shared machine.
  r.predict_ns = median(pred);
  r.update_ns = median(upd);
  if (!repl.empty()) r.replay_update_ns = median(repl);
  r.final_tau = f.state().tau;
  r.counters = f.counters();
  return r;
}

struct Stats {
  double mean = 0, std = 0, max = 0;
};
template <typename F>
Stats stats(std::size_t from, std::size_t to, F err) {
  double s = 0, s2 = 0, mx = 0;
  for (std::size_t i = from; i < to; ++i) {
    const double e = err(i);
    s += e;
    s2 += e * e;
    mx = std::max(mx, e);
  }
  const double n = static_cast<double>(to - from);
  Stats st;
  st.mean = s / n;
  st.std = std::sqrt(std::max(0.0, s2 / n - st.mean * st.mean));
  st.max = mx;
  return st;
}

std::string num(double v, int prec = 4) {
  if (!std::isfinite(v)) return "null";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

// The filter's building blocks in isolation: best of 15 batches (the minimum is
// the figure least disturbed by other processes on a shared machine).
template <class F>
double best_ns(F f, int n) {
  double b = 1e18;
  for (int r = 0; r < 15; ++r) {
    const auto t0 = Clock::now();
    f(n);
    b = std::min(b, std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / n);
  }
  return b;
}

void components() {
  Nominal x;
  x.q = quat_exp(Vec3(0.3, 0.2, 0.1));
  x.v = Vec3(0.1, 0.2, 0.3);
  const Vec3 a0(0.1, 0.2, 9.8), w0(1, 2, 3), a1(0.2, 0.1, 9.7), w1(1.1, 2.1, 2.9), g(0, 0, -9.81);
  TransitionSums s;
  Mat3 R = x.q.toRotationMatrix();
  double sink = 0;
  const double integ = best_ns([&](int n) {
    for (int i = 0; i < n; ++i) {
      integrate(x, R, a0, w0, a1, w1, 1e-3, g, s);
      if ((i & 15) == 15) s.reset();
    }
  }, 20000);
  s.reset();
  for (int i = 0; i < 10; ++i) integrate(x, R, a0, w0, a1, w1, 1e-3, g, s);  // one 10 ms mocap interval
  const MatN P0 = MatN::Identity() * 1e-4;
  Noise nz;
  const double prop = best_ns([&](int n) {
    for (int i = 0; i < n; ++i) {
      MatN P = P0;
      propagate_covariance(P, s, nz, true);
      sink += P(0, 0);
    }
  }, 2000);
  MarkerGeometry gm;
  gm.r_b = Vec3(0.02, -0.01, 0.05);
  const PoseMeas z{x.p + x.q * gm.r_b + Vec3(1e-4, 0, 0), x.q};
  const double fuse = best_ns([&](int n) {
    for (int i = 0; i < n; ++i) {
      MatN P = P0;
      sink += fuse_pose(x, P, z, gm, w0, 2e-4, 1e-3, 27.86, true).dx(0);
    }
  }, 2000);
  std::printf("{\"bench\":\"eskf_components\",\"integrate_ns\":%.1f,\"propagate_covariance_10ms_ns\":%.1f,"
              "\"fuse_pose_ns\":%.1f,\"sink\":%.3g}\n", integ, prop, fuse, sink);
}

void usage() {
  std::puts(
      "usage: hhr-eskf-bench [--duration S] [--repeats N] [--seed N] [--scenario NAME|all] [--method NAME|all]\n"
      "                      [--gate-chi2 X]  (0: no gating for every method)\n"
      "Runs the ESKF on a synthetic 1 kHz IMU + 100 Hz mocap recording of hand-held motion\n"
      "(peak 20 m/s^2, 10 rad/s) in the scenarios aligned, phase, jitter, clock, with the delay\n"
      "methods none, nearest, replay and the zero_latency reference; prints one JSON line each.");
}

}  // namespace

int main(int argc, char** argv) {
  double duration = 60;
  int repeats = 5;
  uint32_t seed = 1;
  std::string only_scenario = "all", only_method = "all";
  double gate = -1;  // < 0: the filter's default (none runs ungated, as the thesis's baseline)
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "hhr-eskf-bench: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") return usage(), 0;
    if (a == "--duration") duration = std::atof(next());
    else if (a == "--repeats") repeats = std::atoi(next());
    else if (a == "--seed") seed = static_cast<uint32_t>(std::atoi(next()));
    else if (a == "--scenario") only_scenario = next();
    else if (a == "--method") only_method = next();
    else if (a == "--gate-chi2") gate = std::atof(next());
    else {
      std::fprintf(stderr, "hhr-eskf-bench: unknown argument %s (see --help)\n", a.c_str());
      return 2;
    }
  }
  if (!(duration >= 5) || repeats < 1) {
    std::fprintf(stderr, "hhr-eskf-bench: need --duration >= 5 and --repeats >= 1\n");
    return 2;
  }
  // One core: pin to the one we are on.
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(sched_getcpu(), &set);
  sched_setaffinity(0, sizeof set, &set);
  const double overhead = clock_overhead_ns();

  components();
  const sim::Trajectory traj(seed, duration, 20.0, 10.0);
  std::fprintf(stderr, "hhr-eskf-bench: trajectory peak accel %.1f m/s^2, peak rate %.1f rad/s, clock overhead %.0f ns\n",
               traj.peak_accel(), traj.peak_rate(), overhead);
  const std::size_t warmup = static_cast<std::size_t>(2.0 * 1000);  // skip the first 2 s (convergence)

  const sim::Scenario scenarios[] = {sim::Scenario::Aligned, sim::Scenario::Phase, sim::Scenario::Jitter,
                                     sim::Scenario::Clock};
  for (sim::Scenario sc : scenarios) {
    if (only_scenario != "all" && only_scenario != sim::to_string(sc)) continue;
    const sim::MocapModel mm = sim::MocapModel::for_scenario(sc);
    const sim::Recording rec = sim::record(traj, sim::ImuModel{}, mm, seed + 100);
    const auto plan_late = sim::schedule(rec, false);
    const auto plan_zero = sim::schedule(rec, true);
    const std::size_t n = rec.imu.size();

    struct M { const char* name; DelayMethod d; bool zero; };
    const M methods[] = {{"zero_latency", DelayMethod::Replay, true},
                         {"none", DelayMethod::None, false},
                         {"nearest", DelayMethod::Nearest, false},
                         {"replay", DelayMethod::Replay, false}};
    Run ref;
    for (const M& m : methods) {
      const bool wanted = only_method == "all" || only_method == m.name;
      if (!wanted && std::strcmp(m.name, "zero_latency") != 0) continue;
      Config cfg;
      cfg.delay = m.d;
      cfg.marker = mm.marker;
      if (m.d == DelayMethod::None) cfg.gate_chi2 = 0;  // see README: gated, "none" rejects most poses and resets
      if (gate >= 0) cfg.gate_chi2 = gate;
      std::vector<double> pr, up, rp;
      Run first;
      for (int k = 0; k < repeats; ++k) {
        Run r = run_once(cfg, rec, m.zero ? plan_zero : plan_late, k == 0, overhead);
        pr.push_back(r.predict_ns);
        up.push_back(r.update_ns);
        if (std::isfinite(r.replay_update_ns)) rp.push_back(r.replay_update_ns);
        if (k == 0) first = std::move(r);
      }
      if (m.zero) ref = first;
      if (!wanted) continue;
      const Stats pe = stats(warmup, n, [&](std::size_t i) { return (first.pos[i] - rec.imu[i].truth.p).norm() * 1e3; });
      const Stats re = stats(warmup, n, [&](std::size_t i) {
        return quat_log(first.quat[i] * rec.imu[i].truth.q.conjugate()).norm() * 1e3;
      });
      const Stats vz = stats(warmup, n, [&](std::size_t i) { return (first.pos[i] - ref.pos[i]).norm() * 1e3; });
      const bool estimates_offset = m.d == DelayMethod::Replay && cfg.estimate_clock_offset;
      const double true_offset = m.zero ? 0.0 : mm.clock_bias_s;
      const double offset_err_ms = estimates_offset ? std::abs(first.final_tau - true_offset) * 1e3 : NAN;
      const Counters& c = first.counters;
      std::printf(
          "{\"bench\":\"eskf\",\"method\":\"%s\",\"scenario\":\"%s\","
          "\"pos_err_mm\":{\"mean\":%s,\"std\":%s,\"max\":%s},\"rot_err_mrad\":{\"mean\":%s,\"max\":%s},"
          "\"vs_zero_latency_mm\":{\"mean\":%s,\"max\":%s},\"predict_ns\":%s,\"update_ns\":%s,"
          "\"replay_update_ns\":%s,\"offset_err_ms\":%s,\"clock_offset_ms\":%s,"
          "\"fused\":%lld,\"gated\":%lld,\"out_of_order\":%lld,\"resets\":%lld,\"repeats\":%d}\n",
          m.name, sim::to_string(sc), num(pe.mean).c_str(), num(pe.std).c_str(), num(pe.max).c_str(),
          num(re.mean).c_str(), num(re.max).c_str(), num(vz.mean).c_str(), num(vz.max).c_str(),
          num(median(pr), 1).c_str(), num(median(up), 1).c_str(), num(median(rp), 1).c_str(),
          num(offset_err_ms).c_str(), estimates_offset ? num(first.final_tau * 1e3).c_str() : "null",
          static_cast<long long>(c.mocap_fused), static_cast<long long>(c.mocap_gated),
          static_cast<long long>(c.mocap_out_of_order), static_cast<long long>(c.resets), repeats);
      std::fflush(stdout);
    }
  }
  return 0;
}
