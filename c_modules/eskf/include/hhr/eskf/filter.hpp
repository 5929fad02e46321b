// hhr::eskf::Filter — IMU-rate error-state Kalman filter fusing late motion
// capture. Pure: no LCM, no I/O, no allocation after construction.
//
//   Filter dut(cfg);
//   dut.add_imu(sample);     // every IMU sample (predict)
//   dut.add_mocap(pose);     // every mocap pose, whenever it arrives (late)
//   dut.output();            // the state at the newest IMU sample
//
// Delay methods (Config::delay), see README.md:
//   None    fuse as if the pose were current (the thesis's "no correction");
//   Nearest thesis eq. 3.17-3.20: innovation against the buffered state nearest
//           the capture time, correction applied to the current state;
//   Replay  exact: rewind to the capture time (interpolating between IMU
//           ticks), fuse there, re-propagate the buffered IMU samples (and any
//           later poses, so out-of-order arrivals are exact too).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "hhr/eskf/core.hpp"
#include "hhr/eskf/ring_buffer.hpp"

namespace hhr::eskf {

enum class DelayMethod { None, Nearest, Replay };
const char* to_string(DelayMethod m);
bool parse_delay_method(const char* s, DelayMethod& out);

// IMU ring capacity: 256 ms of 1 kHz IMU covers max_delay_s + anchor_max_s + margin.
constexpr std::size_t kImuSlots = 256;

struct Config {
  DelayMethod delay = DelayMethod::Replay;
  Noise noise;
  double gravity_mps2 = 9.81;        // known, along -z of the (levelled) mocap world frame
  MarkerGeometry marker;             // marker constellation relative to the IMU
  double mocap_pos_std_m = 2e-4;     // mocap position noise (0.2 mm, the sim's default)
  double mocap_rot_std_rad = 1e-3;   // mocap orientation noise (1 mrad)
  double gate_chi2 = 27.86;          // chi-square(6) 99.99 %: an honest pose fails it 1 in 10^4
  int init_poses = 2;                // tracked poses needed to initialise (2: velocity from their difference)
  double init_max_gap_s = 0.05;      // the init poses must be this close in time
  double max_delay_s = 0.1;          // older poses are "too old" (thesis recordings: 14-31 ms)
  double late_after_s = 0.03;        // a pose arriving later than this after capture counts as late
  double stale_after_s = 0.06;       // no fused pose captured within this: status MOCAP_STALE
  double anchor_max_s = 0.05;        // without poses, propagate the covariance at least this often
  int reset_after_gated = 25;        // consecutive gated tracked poses (0.25 s at 100 Hz) => diverged
  double max_speed_mps = 20.0;       // faster than a hand can move => diverged
  double max_pos_std_m = 1.0;        // predicted so long the estimate is meaningless => reset
  double imu_accel_max_mps2 = 160;   // 16 g: beyond any hand motion, and beyond common IMU ranges
  double imu_gyro_max_rps = 35;      // 2000 deg/s, the usual gyro full scale
  double imu_max_dt_s = 0.05;        // an IMU gap longer than this cannot be integrated: reset
  bool estimate_clock_offset = true; // augment the state with the mocap clock offset (replay only)
  double clock_offset_init_s = 0.0;
  double clock_offset_std_s = 5e-3;  // prior std of the offset
  // Initial standard deviations (the pose part is set from the mocap noise).
  double init_vel_std_mps = 0.1;
  double init_accel_bias_std = 0.2;  // m/s^2
  double init_gyro_bias_std = 0.02;  // rad/s
  // Returns "" if valid, else what is wrong (field name and value).
  std::string validate() const;
};

struct ImuSample {
  int64_t t_us = 0;
  Vec3 accel = Vec3::Zero();   // specific force, body, m/s^2
  Vec3 gyro = Vec3::Zero();    // rad/s, body
  int32_t seq = 0;
  bool has_seq = true;
};

struct MocapSample {
  int64_t stamp_us = 0;        // capture time as stamped by the mocap clock
  int64_t recv_us = 0;         // arrival time on the bus
  Vec3 pos = Vec3::Zero();     // marker frame origin, world
  Quat quat = Quat::Identity();// marker frame -> world
  bool tracked = true;
};

enum class Status : int8_t { Initialising = 0, Ok = 1, MocapStale = 2, Reset = 3 };

struct Counters {
  int64_t imu_in = 0, imu_bad = 0, imu_out_of_range = 0, imu_out_of_order = 0, imu_dropped = 0, imu_gaps = 0;
  int64_t mocap_in = 0, mocap_bad = 0, mocap_untracked = 0, mocap_fused = 0, mocap_gated = 0, mocap_late = 0,
          mocap_out_of_order = 0, mocap_duplicate = 0, mocap_too_old = 0, mocap_before_init = 0;
  int64_t replays = 0, resets = 0, inits = 0;
};

struct Output {
  int64_t t_us = 0;
  Nominal x;
  Vec3 ang_vel = Vec3::Zero();   // bias-corrected, body
  Vec3 pos_std = Vec3::Zero();
  Vec3 rot_std = Vec3::Zero();
  Status status = Status::Initialising;
};

enum class ImuResult { Accepted, Bad, OutOfRange, OutOfOrder, GapReset };
enum class MocapResult { Fused, Pending, Gated, Untracked, Bad, Duplicate, OutOfOrder, TooOld, Initialising,
                         Initialised, Reset };

class Filter {
 public:
  static constexpr std::size_t kSlots = kImuSlots;
  static constexpr std::size_t kSnapshots = 64;   // one per fused pose (100 Hz) or anchor: > 0.3 s
  static constexpr std::size_t kMeas = 32;        // poses kept for re-fusion on replay: 0.32 s at 100 Hz

  explicit Filter(const Config& cfg);
  Filter(const Filter&) = default;                // copied once, never in the sample path
  Filter& operator=(const Filter&) = default;

  ImuResult add_imu(const ImuSample& s);
  MocapResult add_mocap(const MocapSample& m);

  // The estimate at the newest IMU sample (standard deviations propagated to it).
  Output output() const;
  bool initialised() const { return initialised_; }
  const Nominal& state() const { return cursor_.x; }   // nominal state at the newest sample (no std)
  const Counters& counters() const { return counters_; }
  const Config& config() const { return cfg_; }
  const MatN& anchor_covariance() const { return P_; }   // P at the last fusion/anchor time (tests)
  MatN head_covariance() const;                          // P propagated to the newest sample

 private:
  struct Slot {
    int64_t t_us;
    double t;          // s since t0
    Vec3 a, w;         // the IMU sample
    Nominal x;         // state after integrating up to t (valid once initialised)
  };
  struct Cursor {      // where the filter's timeline is: time, last slot integrated, IMU at that time
    double t = 0;
    uint64_t slot = 0;
    Vec3 a = Vec3::Zero(), w = Vec3::Zero();
    Nominal x;
    Mat3 R = Mat3::Identity();   // x.q as a matrix, kept in step with x.q
  };
  struct Snapshot {
    Cursor c;
    MatN P;
    int64_t fused_stamp_us;   // newest pose already fused on this timeline (not to fuse again)
  };
  struct Meas {
    int64_t stamp_us;
    PoseMeas z;
    bool evaluated;    // gating already counted once
    bool accepted;     // outcome of the latest fusion of this pose
  };

  double secs(int64_t us) const { return static_cast<double>(us - t0_us_) * 1e-6; }
  bool clock_state() const { return cfg_.delay == DelayMethod::Replay && cfg_.estimate_clock_offset; }
  double meas_time(const Meas& m) const { return secs(m.stamp_us) - (clock_state() ? cursor_.x.tau : 0.0); }
  void advance_to(uint64_t slot_seq);
  void step_to(double t, const Vec3& a, const Vec3& w);
  void anchor_here();
  void fuse_here(Meas& m, const Nominal& lin, const Vec3& omega_b, double t_meas);
  bool try_init(const MocapSample& m);
  // add_mocap's steps: checks and counters common to every delay method (a
  // value means the pose is answered and not fused), then one method each
  // (src/delay_methods.cpp) fusing the pose buffered at meas_[i].
  std::optional<MocapResult> screen_mocap(const MocapSample& in, MocapSample* out);
  MocapResult fuse_at_newest(int i);
  MocapResult fuse_at_nearest(int i);
  MocapResult fuse_by_replay(int i);
  void reset(bool diverged);
  bool diverged();
  int insert_meas(const Meas& m);   // its index, in capture-time order

  Config cfg_;
  RingBuffer<Slot, kSlots> slots_;
  RingBuffer<Snapshot, kSnapshots> snaps_;
  std::array<Meas, kMeas> meas_{};
  int n_meas_ = 0;
  int next_meas_ = 0;                 // first pose not yet fused on the current timeline (replay)
  int64_t timeline_stamp_us_ = INT64_MIN;  // newest pose fused on the current timeline
  Cursor cursor_;
  MatN P_ = MatN::Zero();             // covariance at the anchor
  TransitionSums sums_;               // since the anchor
  VecN last_dx_ = VecN::Zero();       // the latest injected error state (nearest: buffer correction)
  uint64_t init_slot_ = 0;            // first slot whose buffered state is valid
  int64_t t0_us_ = 0;
  bool have_t0_ = false;
  bool initialised_ = false;
  bool reset_report_pending_ = false; // a reset happened: flag the next IMU sample STATUS_RESET
  int64_t reset_report_us_ = INT64_MIN;
  bool gated_divergence_ = false;     // too many consecutive gated poses
  bool p_changed_ = false;            // P_ changed since the last divergence check
  int64_t last_imu_us_ = INT64_MIN;
  int32_t last_seq_ = 0;
  bool have_seq_ = false;
  // initialisation
  MocapSample init_prev_{};
  int init_count_ = 0;
  // bookkeeping
  double last_fused_t_ = -1e300;      // capture time of the newest accepted pose
  int64_t newest_stamp_us_ = INT64_MIN;
  int consecutive_gated_ = 0;
  Counters counters_;
};

}  // namespace hhr::eskf
