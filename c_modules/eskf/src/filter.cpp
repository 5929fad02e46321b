#include "hhr/eskf/filter.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>
#include <sstream>

namespace hhr::eskf {

const char* to_string(DelayMethod m) {
  switch (m) {
    case DelayMethod::None: return "none";
    case DelayMethod::Nearest: return "nearest";
    case DelayMethod::Replay: return "replay";
  }
  return "?";
}

bool parse_delay_method(const char* s, DelayMethod& out) {
  if (!std::strcmp(s, "none")) return out = DelayMethod::None, true;
  if (!std::strcmp(s, "nearest")) return out = DelayMethod::Nearest, true;
  if (!std::strcmp(s, "replay")) return out = DelayMethod::Replay, true;
  return false;
}

std::string Config::validate() const {
  std::ostringstream e;
  auto pos = [&](const char* name, double v) {
    if (!(v > 0) || !std::isfinite(v)) e << name << " must be > 0 (got " << v << "); ";
  };
  auto nonneg = [&](const char* name, double v) {
    if (!(v >= 0) || !std::isfinite(v)) e << name << " must be >= 0 (got " << v << "); ";
  };
  pos("filter.gravity_mps2", gravity_mps2);
  pos("noise.accel", noise.accel);
  pos("noise.gyro", noise.gyro);
  nonneg("noise.accel_bias", noise.accel_bias);
  nonneg("noise.gyro_bias", noise.gyro_bias);
  nonneg("noise.clock", noise.clock);
  pos("mocap.pos_std_m", mocap_pos_std_m);
  pos("mocap.rot_std_rad", mocap_rot_std_rad);
  nonneg("mocap.gate_chi2", gate_chi2);
  if (init_poses < 1 || init_poses > 10) e << "init.poses must be 1..10 (got " << init_poses << "); ";
  pos("init.max_gap_s", init_max_gap_s);
  pos("delay.max_delay_s", max_delay_s);
  // A replay may restore a snapshot up to anchor_max_s older than the oldest pose it accepts,
  // and every IMU sample after it must still be buffered (kImuSlots at up to 1 kHz).
  if (max_delay_s + anchor_max_s + 0.02 > kImuSlots * 1e-3)
    e << "delay.max_delay_s + delay.anchor_max_s must stay below " << kImuSlots * 1e-3 - 0.02
      << " s (the IMU ring holds " << kImuSlots << " samples at 1 kHz); ";
  pos("delay.late_after_s", late_after_s);
  pos("status.stale_after_s", stale_after_s);
  pos("delay.anchor_max_s", anchor_max_s);
  if (reset_after_gated < 1) e << "reset.after_gated must be >= 1; ";
  pos("reset.max_speed_mps", max_speed_mps);
  pos("reset.max_pos_std_m", max_pos_std_m);
  pos("imu.accel_max_mps2", imu_accel_max_mps2);
  pos("imu.gyro_max_rps", imu_gyro_max_rps);
  pos("imu.max_dt_s", imu_max_dt_s);
  if (!std::isfinite(clock_offset_init_s)) e << "clock.offset_init_s must be finite; ";
  nonneg("clock.offset_std_s", clock_offset_std_s);
  pos("init.vel_std_mps", init_vel_std_mps);
  pos("init.accel_bias_std", init_accel_bias_std);
  pos("init.gyro_bias_std", init_gyro_bias_std);
  if (!marker.r_b.allFinite() || std::abs(marker.q_bm.norm() - 1.0) > 1e-6)
    e << "mocap.marker_pos_m / marker_quat must be finite and the quaternion unit; ";
  return e.str();
}

Filter::Filter(const Config& cfg) : cfg_(cfg) {}

ImuResult Filter::add_imu(const ImuSample& s) {
  ++counters_.imu_in;
  if (!s.accel.allFinite() || !s.gyro.allFinite()) {
    ++counters_.imu_bad;
    return ImuResult::Bad;
  }
  if (s.accel.cwiseAbs().maxCoeff() > cfg_.imu_accel_max_mps2 || s.gyro.cwiseAbs().maxCoeff() > cfg_.imu_gyro_max_rps) {
    ++counters_.imu_out_of_range;
    return ImuResult::OutOfRange;
  }
  if (last_imu_us_ != INT64_MIN && s.t_us <= last_imu_us_) {
    ++counters_.imu_out_of_order;
    return ImuResult::OutOfOrder;
  }
  if (s.has_seq && have_seq_) {
    const int64_t gap = static_cast<int64_t>(s.seq) - last_seq_ - 1;
    if (gap > 0) counters_.imu_dropped += gap;
  }
  have_seq_ = s.has_seq;
  last_seq_ = s.seq;
  ImuResult result = ImuResult::Accepted;
  if (!have_t0_) {
    t0_us_ = s.t_us;
    have_t0_ = true;
  }
  if (last_imu_us_ != INT64_MIN && (s.t_us - last_imu_us_) * 1e-6 > cfg_.imu_max_dt_s) {
    // Cannot integrate across the gap: start again (the buffered samples are useless too).
    ++counters_.imu_gaps;
    if (initialised_) reset(false);
    slots_.clear();
    result = ImuResult::GapReset;
  }
  last_imu_us_ = s.t_us;
  slots_.push_back(Slot{s.t_us, secs(s.t_us), s.accel, s.gyro, cursor_.x});
  if (reset_report_pending_) {  // a reset between samples is flagged on the next one
    reset_report_pending_ = false;
    reset_report_us_ = s.t_us;
  }
  if (!initialised_) return result;
  advance_to(slots_.end_seq() - 1);
  if (sums_.T > cfg_.anchor_max_s) anchor_here();
  if (gated_divergence_ || diverged()) {
    reset(true);
    reset_report_pending_ = false;
    reset_report_us_ = s.t_us;
  }
  return result;
}

void Filter::step_to(double t, const Vec3& a, const Vec3& w) {
  const double dt = t - cursor_.t;
  if (dt > 0) integrate(cursor_.x, cursor_.R, cursor_.a, cursor_.w, a, w, dt, Vec3(0, 0, -cfg_.gravity_mps2), sums_);
  cursor_.t = t;
  cursor_.a = a;
  cursor_.w = w;
}

void Filter::advance_to(uint64_t seq) {
  for (uint64_t k = cursor_.slot + 1; k <= seq; ++k) {
    Slot& s = slots_.at(k);
    if (cfg_.delay == DelayMethod::Replay) {
      // Poses captured inside this IMU interval: integrate to the capture time
      // (IMU interpolated linearly), fuse there, carry on.
      while (next_meas_ < n_meas_) {
        Meas& m = meas_[next_meas_];
        const double tm = meas_time(m);
        if (tm > s.t) break;
        if (tm > cursor_.t) {
          const double f = (tm - cursor_.t) / (s.t - cursor_.t);
          step_to(tm, cursor_.a + f * (s.a - cursor_.a), cursor_.w + f * (s.w - cursor_.w));
        }
        fuse_here(m, cursor_.x, cursor_.w - cursor_.x.bg, tm);
        ++next_meas_;
      }
    }
    step_to(s.t, s.a, s.w);
    cursor_.slot = k;
    s.x = cursor_.x;
  }
}

void Filter::anchor_here() {
  p_changed_ = true;
  propagate_covariance(P_, sums_, cfg_.noise, clock_state());
  sums_.reset();
  snaps_.push_back(Snapshot{cursor_, P_, timeline_stamp_us_});
}

void Filter::fuse_here(Meas& m, const Nominal& lin, const Vec3& omega_b, double t_meas) {
  p_changed_ = true;
  propagate_covariance(P_, sums_, cfg_.noise, clock_state());
  sums_.reset();
  const FuseResult r = fuse_pose(lin, P_, m.z, cfg_.marker, omega_b, cfg_.mocap_pos_std_m, cfg_.mocap_rot_std_rad,
                                 cfg_.gate_chi2, clock_state());
  last_dx_ = r.dx;
  if (r.accepted) {
    inject(cursor_.x, r.dx);
    cursor_.R = cursor_.x.q.toRotationMatrix();
    if (t_meas > last_fused_t_) last_fused_t_ = t_meas;
  }
  m.accepted = r.accepted;
  timeline_stamp_us_ = m.stamp_us;
  if (!m.evaluated) {
    m.evaluated = true;
    if (r.accepted) {
      ++counters_.mocap_fused;
      consecutive_gated_ = 0;
    } else {
      ++counters_.mocap_gated;
      if (++consecutive_gated_ >= cfg_.reset_after_gated) gated_divergence_ = true;
    }
  }
  snaps_.push_back(Snapshot{cursor_, P_, timeline_stamp_us_});
}

int Filter::insert_meas(const Meas& m) {
  if (n_meas_ == static_cast<int>(kMeas)) {  // forget the oldest (older than any restorable snapshot)
    for (int i = 1; i < n_meas_; ++i) meas_[i - 1] = meas_[i];
    --n_meas_;
    if (next_meas_ > 0) --next_meas_;
  }
  int i = n_meas_;
  while (i > 0 && meas_[i - 1].stamp_us > m.stamp_us) {
    meas_[i] = meas_[i - 1];
    --i;
  }
  meas_[i] = m;
  ++n_meas_;
  if (i < next_meas_) ++next_meas_;
  return i;
}

MocapResult Filter::add_mocap(const MocapSample& in) {
  MocapSample m;
  if (const std::optional<MocapResult> answered = screen_mocap(in, &m)) return *answered;
  const int i = insert_meas(Meas{m.stamp_us, PoseMeas{m.pos, m.quat}, false, false});
  MocapResult result = MocapResult::Fused;
  switch (cfg_.delay) {
    case DelayMethod::None: result = fuse_at_newest(i); break;
    case DelayMethod::Nearest: result = fuse_at_nearest(i); break;
    case DelayMethod::Replay: result = fuse_by_replay(i); break;
  }
  if (result == MocapResult::Pending || result == MocapResult::TooOld) return result;
  if (gated_divergence_ || diverged()) {
    reset(true);
    return MocapResult::Reset;
  }
  return result;
}

std::optional<MocapResult> Filter::screen_mocap(const MocapSample& in, MocapSample* out) {
  ++counters_.mocap_in;
  const double qn = in.quat.norm();
  if (!in.pos.allFinite() || !in.quat.coeffs().allFinite() || std::abs(qn - 1.0) > 1e-2) {
    ++counters_.mocap_bad;
    return MocapResult::Bad;
  }
  if (!in.tracked) {
    ++counters_.mocap_untracked;
    return MocapResult::Untracked;
  }
  if (static_cast<double>(in.recv_us - in.stamp_us) * 1e-6 > cfg_.late_after_s) ++counters_.mocap_late;
  MocapSample& m = *out;
  m = in;
  m.quat.normalize();
  if (!have_t0_) {
    ++counters_.mocap_before_init;
    return MocapResult::Initialising;
  }
  if (!initialised_) {
    if (try_init(m)) return MocapResult::Initialised;
    ++counters_.mocap_before_init;
    return MocapResult::Initialising;
  }
  if (cursor_.t - meas_time(Meas{m.stamp_us, {}, false, false}) > cfg_.max_delay_s) {
    ++counters_.mocap_too_old;
    return MocapResult::TooOld;
  }
  if (m.stamp_us == newest_stamp_us_) {
    ++counters_.mocap_duplicate;
    return MocapResult::Duplicate;
  }
  for (int i = 0; i < n_meas_; ++i)
    if (meas_[i].stamp_us == m.stamp_us) {
      ++counters_.mocap_duplicate;
      return MocapResult::Duplicate;
    }
  if (m.stamp_us < newest_stamp_us_) {
    ++counters_.mocap_out_of_order;
    if (cfg_.delay != DelayMethod::Replay) return MocapResult::OutOfOrder;  // would pull the state backwards
  } else {
    newest_stamp_us_ = m.stamp_us;
  }
  return std::nullopt;
}

bool Filter::try_init(const MocapSample& m) {
  const double gap = static_cast<double>(m.stamp_us - init_prev_.stamp_us) * 1e-6;
  if (init_count_ > 0 && gap > 0 && gap <= cfg_.init_max_gap_s)
    ++init_count_;
  else
    init_count_ = 1;
  const MocapSample prev = init_prev_;
  init_prev_ = m;
  if (init_count_ < cfg_.init_poses) return false;

  const MarkerGeometry& g = cfg_.marker;
  Nominal x;
  x.q = (m.quat * g.q_bm.conjugate()).normalized();
  x.p = m.pos - x.q * g.r_b;
  if (cfg_.init_poses >= 2) {
    const Quat q_prev = (prev.quat * g.q_bm.conjugate()).normalized();
    const Vec3 p_prev = prev.pos - q_prev * g.r_b;
    x.v = (x.p - p_prev) / gap;
  }
  x.tau = clock_state() ? cfg_.clock_offset_init_s : 0.0;
  const double tm = secs(m.stamp_us) - x.tau;
  // Start on the newest buffered IMU sample at or before the capture time.
  uint64_t k = slots_.end_seq() - 1;
  while (k > slots_.begin_seq() && slots_.at(k).t > tm) --k;
  const Slot& s = slots_.at(k);
  x.p -= x.v * (tm - s.t);
  cursor_ = Cursor{s.t, k, s.a, s.w, x, x.q.toRotationMatrix()};
  slots_.at(k).x = x;
  init_slot_ = k;
  P_.setZero();
  const double sp = 3 * cfg_.mocap_pos_std_m, sr = 3 * cfg_.mocap_rot_std_rad;
  P_.diagonal().segment<3>(kP).setConstant(sp * sp);
  P_.diagonal().segment<3>(kV).setConstant(cfg_.init_vel_std_mps * cfg_.init_vel_std_mps);
  P_.diagonal().segment<3>(kTh).setConstant(sr * sr);
  P_.diagonal().segment<3>(kAb).setConstant(cfg_.init_accel_bias_std * cfg_.init_accel_bias_std);
  P_.diagonal().segment<3>(kBg).setConstant(cfg_.init_gyro_bias_std * cfg_.init_gyro_bias_std);
  P_(kTau, kTau) = clock_state() ? cfg_.clock_offset_std_s * cfg_.clock_offset_std_s : 0.0;
  sums_.reset();
  snaps_.clear();
  snaps_.push_back(Snapshot{cursor_, P_, timeline_stamp_us_});
  n_meas_ = next_meas_ = 0;
  newest_stamp_us_ = m.stamp_us;
  timeline_stamp_us_ = m.stamp_us;
  last_fused_t_ = tm;
  consecutive_gated_ = 0;
  gated_divergence_ = false;
  initialised_ = true;
  ++counters_.inits;
  advance_to(slots_.end_seq() - 1);
  return true;
}

void Filter::reset(bool /*diverged*/) {
  ++counters_.resets;
  initialised_ = false;
  reset_report_pending_ = true;
  init_count_ = 0;
  snaps_.clear();
  n_meas_ = next_meas_ = 0;
  sums_.reset();
  gated_divergence_ = false;
  consecutive_gated_ = 0;
  newest_stamp_us_ = INT64_MIN;
}

bool Filter::diverged() {
  const Nominal& x = cursor_.x;
  if (!x.p.allFinite() || !x.v.allFinite() || !x.q.coeffs().allFinite() || !x.ab.allFinite() || !x.bg.allFinite() ||
      !std::isfinite(x.tau))
    return true;
  if (x.v.squaredNorm() > cfg_.max_speed_mps * cfg_.max_speed_mps) return true;
  if (!p_changed_) return false;  // P only changes at fusions and anchors: check it then
  p_changed_ = false;
  if (!P_.allFinite() || P_.diagonal().minCoeff() < 0) return true;
  if (P_.diagonal().head<3>().maxCoeff() > cfg_.max_pos_std_m * cfg_.max_pos_std_m) return true;
  return false;
}

MatN Filter::head_covariance() const {
  MatN P = P_;
  propagate_covariance(P, sums_, cfg_.noise, clock_state());
  return P;
}

Output Filter::output() const {
  Output o;
  if (slots_.empty()) return o;
  o.t_us = slots_.back().t_us;
  if (!initialised_) {
    o.status = o.t_us == reset_report_us_ ? Status::Reset : Status::Initialising;
    return o;
  }
  o.x = cursor_.x;
  o.ang_vel = cursor_.w - cursor_.x.bg;
  const MatN P = head_covariance();
  o.pos_std = P.diagonal().segment<3>(kP).cwiseSqrt();
  o.rot_std = P.diagonal().segment<3>(kTh).cwiseSqrt();
  if (o.t_us == reset_report_us_)
    o.status = Status::Reset;
  else if (cursor_.t - last_fused_t_ > cfg_.stale_after_s)
    o.status = Status::MocapStale;
  else
    o.status = Status::Ok;
  return o;
}

}  // namespace hhr::eskf
