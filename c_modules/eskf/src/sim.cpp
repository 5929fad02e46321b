#include "hhr/eskf/sim.hpp"

#include <algorithm>
#include <cmath>

namespace hhr::eskf::sim {

namespace {
constexpr double kTwoPi = 6.283185307179586;

// Right Jacobian of SO(3): omega_b = J_r(phi) phi_dot for R = Exp(phi).
Mat3 right_jacobian(const Vec3& phi) {
  const double a = phi.norm();
  const Mat3 K = skew(phi);
  if (a < 1e-6) return Mat3::Identity() - 0.5 * K;
  return Mat3::Identity() - (1 - std::cos(a)) / (a * a) * K + (a - std::sin(a)) / (a * a * a) * K * K;
}
}  // namespace

Trajectory::Trajectory(uint32_t seed, double duration_s, double peak_accel, double peak_rate)
    : duration_(duration_s) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // Arm motion 0.15-3 Hz with amplitude falling as f^-1.5 (slow sweeps are large),
  // plus two tremor lines in 8-12 Hz (physiological tremor band).
  const double arm_f[5] = {0.15, 0.35, 0.8, 1.6, 2.9};
  for (int ax = 0; ax < 3; ++ax) {
    for (int i = 0; i < 5; ++i) {
      const double f = arm_f[i] * (0.8 + 0.4 * u(rng));
      pos_[ax].push_back({std::pow(f, -1.5), f, kTwoPi * u(rng)});
      const double fr = arm_f[i] * (0.8 + 0.4 * u(rng));
      rot_[ax].push_back({std::pow(fr, -1.2), fr, kTwoPi * u(rng)});
    }
    for (int i = 0; i < 2; ++i) {
      const double f = 8.0 + 4.0 * u(rng);
      pos_[ax].push_back({0.02 * std::pow(f, -1.5), f, kTwoPi * u(rng)});
      rot_[ax].push_back({0.02 * std::pow(f, -1.2), f, kTwoPi * u(rng)});
    }
  }
  // Scale to the requested peaks, measured on a 1 kHz grid (omega is not linear
  // in the rotation amplitude through J_r: iterate).
  auto peak = [&](auto fn) {
    double m = 0;
    for (double t = 0; t <= duration_; t += 1e-3) m = std::max(m, fn(t));
    return m;
  };
  if (peak_accel > 0) {
    pos_scale_ = 1.0;
    pos_scale_ = peak_accel / peak([&](double t) { return eval_pos(t, 2).norm(); });
  } else {
    pos_scale_ = 0.0;
  }
  if (peak_rate > 0) {
    for (int it = 0; it < 4; ++it)
      rot_scale_ *= peak_rate / peak([&](double t) { return eval(t).w_b.norm(); });
  } else {
    rot_scale_ = 0.0;
  }
  measured_accel_ = peak([&](double t) { return eval_pos(t, 2).norm(); });
  measured_rate_ = peak([&](double t) { return eval(t).w_b.norm(); });
}

Vec3 Trajectory::eval_pos(double t, int d) const {
  Vec3 r = Vec3::Zero();
  for (int ax = 0; ax < 3; ++ax)
    for (const Wave& w : pos_[ax]) {
      const double om = kTwoPi * w.freq_hz, arg = om * t + w.phase;
      const double s[4] = {std::sin(arg), om * std::cos(arg), -om * om * std::sin(arg), 0};
      r[ax] += w.amp * s[d];
    }
  r *= pos_scale_;
  if (d == 0) r += p0_;
  return r;
}

Vec3 Trajectory::eval_phi(double t, int d) const {
  Vec3 r = Vec3::Zero();
  for (int ax = 0; ax < 3; ++ax)
    for (const Wave& w : rot_[ax]) {
      const double om = kTwoPi * w.freq_hz, arg = om * t + w.phase;
      r[ax] += w.amp * (d == 0 ? std::sin(arg) : om * std::cos(arg));
    }
  r *= rot_scale_;
  if (d == 0) r += phi0_;
  return r;
}

Truth Trajectory::eval(double t) const {
  Truth x;
  x.p = eval_pos(t, 0);
  x.v = eval_pos(t, 1);
  x.a = eval_pos(t, 2);
  const Vec3 phi = eval_phi(t, 0);
  x.q = quat_exp(phi);
  x.w_b = right_jacobian(phi) * eval_phi(t, 1);
  return x;
}

const char* to_string(Scenario s) {
  switch (s) {
    case Scenario::Aligned: return "aligned";
    case Scenario::Phase: return "phase";
    case Scenario::Jitter: return "jitter";
    case Scenario::Clock: return "clock";
  }
  return "?";
}

MocapModel MocapModel::for_scenario(Scenario s) {
  MocapModel m;
  switch (s) {
    case Scenario::Aligned: break;
    case Scenario::Phase: m.phase_s = 0.0005; break;
    case Scenario::Jitter: m.latency_max_s = 0.024; break;
    case Scenario::Clock: m.clock_bias_s = 0.002; break;
  }
  return m;
}

Recording record(const Trajectory& traj, const ImuModel& im, const MocapModel& mm, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto gauss3 = [&](double s) {
    const double x = n01(rng), y = n01(rng), z = n01(rng);  // sequenced: same stream on every compiler
    Vec3 v(x, y, z);
    return Vec3(v * s);
  };
  Recording r;
  const double dt = 1.0 / im.rate_hz;
  const int64_t n_imu = static_cast<int64_t>(traj.duration() * im.rate_hz);
  r.imu.reserve(static_cast<std::size_t>(n_imu));
  Vec3 ba = gauss3(im.accel_bias0), bg = gauss3(im.gyro_bias0);
  const double sa = im.accel_noise * std::sqrt(im.rate_hz), sg = im.gyro_noise * std::sqrt(im.rate_hz);
  const Vec3 g(0, 0, -im.gravity);
  for (int64_t k = 0; k < n_imu; ++k) {
    ImuEvent e;
    e.s.t_us = static_cast<int64_t>(std::llround(k * dt * 1e6));
    e.s.seq = static_cast<int32_t>(k);
    e.truth = traj.eval(k * dt);
    e.s.accel = e.truth.q.conjugate() * (e.truth.a - g) + ba + gauss3(sa);
    e.s.gyro = e.truth.w_b + bg + gauss3(sg);
    e.accel_bias = ba;
    e.gyro_bias = bg;
    r.imu.push_back(e);
    ba += gauss3(im.accel_bias_walk * std::sqrt(dt));
    bg += gauss3(im.gyro_bias_walk * std::sqrt(dt));
  }
  std::uniform_real_distribution<double> ulat(mm.latency_s, std::max(mm.latency_s, mm.latency_max_s));
  const double period = 1.0 / mm.rate_hz;
  for (int64_t k = 1;; ++k) {
    const double tc = k * period + mm.phase_s;
    if (tc > traj.duration() - 0.1) break;
    const Truth x = traj.eval(tc);
    MocapEvent e;
    e.true_capture_us = static_cast<int64_t>(std::llround(tc * 1e6));
    e.m.stamp_us = e.true_capture_us + static_cast<int64_t>(std::llround(mm.clock_bias_s * 1e6));
    e.m.recv_us = e.true_capture_us + static_cast<int64_t>(std::llround(ulat(rng) * 1e6));
    const Quat q_m = x.q * mm.marker.q_bm;
    e.m.pos = x.p + x.q * mm.marker.r_b + gauss3(mm.pos_noise_m);
    e.m.quat = (quat_exp(gauss3(mm.rot_noise_rad)) * q_m).normalized();
    e.m.tracked = true;
    r.mocap.push_back(e);
  }
  std::stable_sort(r.mocap.begin(), r.mocap.end(),
                   [](const MocapEvent& a, const MocapEvent& b) { return a.m.recv_us < b.m.recv_us; });
  return r;
}

std::vector<Delivery> schedule(const Recording& r, bool zero_latency) {
  std::vector<const MocapEvent*> order;
  order.reserve(r.mocap.size());
  for (const auto& e : r.mocap) order.push_back(&e);
  if (zero_latency)
    std::stable_sort(order.begin(), order.end(),
                     [](const MocapEvent* a, const MocapEvent* b) { return a->true_capture_us < b->true_capture_us; });
  std::vector<Delivery> out;
  out.reserve(r.imu.size() + order.size());
  std::size_t j = 0;
  for (std::size_t i = 0; i < r.imu.size(); ++i) {
    const int64_t t = r.imu[i].s.t_us;
    while (j < order.size()) {
      const MocapEvent& e = *order[j];
      const int64_t arrive = zero_latency ? e.true_capture_us - 1 : e.m.recv_us;
      if (arrive >= t) break;
      Delivery d{false, 0, e.m};
      if (zero_latency) d.m.stamp_us = d.m.recv_us = e.true_capture_us;
      out.push_back(d);
      ++j;
    }
    out.push_back(Delivery{true, i, MocapSample{}});
  }
  return out;
}

}  // namespace hhr::eskf::sim
