// Synthetic hand-held motion, IMU and motion capture for the ESKF's tests and
// bench (not part of the filter). Deterministic for a given seed.
//
// Trajectory: position and rotation vector are sums of sinusoids (0.15-3 Hz
// arm motion plus 8-12 Hz tremor), with closed-form derivatives, scaled so the
// peak acceleration and angular rate over the run hit the requested values.
// R(t) = Exp(phi(t)), body rate omega_b = J_r(phi) phi_dot (exact).
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "hhr/eskf/core.hpp"
#include "hhr/eskf/filter.hpp"

namespace hhr::eskf::sim {

struct Truth {
  Vec3 p, v, a;    // IMU origin, world
  Quat q;          // body -> world
  Vec3 w_b;        // body rate
};

class Trajectory {
 public:
  // peak_accel 0 or peak_rate 0: that part is still (a body at rest if both are 0).
  Trajectory(uint32_t seed, double duration_s, double peak_accel_mps2, double peak_rate_rps);
  Truth eval(double t) const;
  double duration() const { return duration_; }
  double peak_accel() const { return measured_accel_; }
  double peak_rate() const { return measured_rate_; }

 private:
  struct Wave { double amp, freq_hz, phase; };
  static constexpr int kWaves = 7;
  Vec3 eval_pos(double t, int deriv) const;
  Vec3 eval_phi(double t, int deriv) const;
  std::vector<Wave> pos_[3], rot_[3];
  double pos_scale_ = 1, rot_scale_ = 1, duration_;
  Vec3 p0_{0.3, 0.0, 1.0}, phi0_{0.1, -0.2, 0.3};
  double measured_accel_ = 0, measured_rate_ = 0;
};

struct ImuModel {
  double rate_hz = 1000;
  double accel_noise = 2e-3;       // m/s^2/sqrt(Hz)
  double gyro_noise = 2e-4;        // rad/s/sqrt(Hz)
  double accel_bias0 = 0.05;       // std of the initial bias, m/s^2
  double gyro_bias0 = 5e-3;        // rad/s
  double accel_bias_walk = 2e-4;   // m/s^3/sqrt(Hz)
  double gyro_bias_walk = 2e-5;    // rad/s^2/sqrt(Hz)
  double gravity = 9.81;
};

enum class Scenario { Aligned, Phase, Jitter, Clock };
const char* to_string(Scenario s);

struct MocapModel {
  double rate_hz = 100;
  double pos_noise_m = 2e-4;
  double rot_noise_rad = 1e-3;
  double latency_s = 0.013;
  double latency_max_s = 0.013;    // > latency_s: uniform jitter between the two
  double phase_s = 0.0;            // capture times offset from the IMU ticks
  double clock_bias_s = 0.0;       // stamp = true capture time + bias
  MarkerGeometry marker;
  static MocapModel for_scenario(Scenario s);
};

struct ImuEvent {
  ImuSample s;
  Truth truth;
  Vec3 accel_bias, gyro_bias;
};
struct MocapEvent {
  MocapSample m;
  int64_t true_capture_us;
};

struct Recording {
  std::vector<ImuEvent> imu;       // in time order
  std::vector<MocapEvent> mocap;   // in arrival (recv) order
};

Recording record(const Trajectory& traj, const ImuModel& imu, const MocapModel& mocap, uint32_t seed);

// One input to the filter, in the order a process would see them.
struct Delivery {
  bool is_imu;
  std::size_t imu_index;   // is_imu: index into Recording::imu
  MocapSample m;           // !is_imu: the pose as delivered
};

// Arrival order: a pose arriving between two IMU samples is handled before the
// later one. zero_latency: each pose is delivered with its true capture stamp
// just before the IMU sample at or after its capture (the thesis's reordered
// reference), so the filter fuses it exactly at its capture time.
std::vector<Delivery> schedule(const Recording& r, bool zero_latency);

// Feeds a recording to a filter; on_sample(i) runs after IMU sample i.
template <typename OnSample>
void play(Filter& f, const Recording& r, bool zero_latency, OnSample&& on_sample) {
  for (const Delivery& d : schedule(r, zero_latency)) {
    if (d.is_imu) {
      f.add_imu(r.imu[d.imu_index].s);
      on_sample(d.imu_index);
    } else {
      f.add_mocap(d.m);
    }
  }
}

// Position error (m) and rotation error (rad) of a state against truth.
inline double pos_error(const Nominal& x, const Truth& t) { return (x.p - t.p).norm(); }
inline double rot_error(const Nominal& x, const Truth& t) { return quat_log(x.q * t.q.conjugate()).norm(); }

}  // namespace hhr::eskf::sim
