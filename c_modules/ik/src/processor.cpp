#include "hhr/ik/processor.hpp"

#include <cmath>

namespace hhr::ik {

namespace {

bool finite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

bool within_world(const double* v) {
  return std::fabs(v[0]) < kMaxCoordM && std::fabs(v[1]) < kMaxCoordM && std::fabs(v[2]) < kMaxCoordM;
}

Eigen::Quaterniond quat(const StateIn& s) { return Eigen::Quaterniond(s.quat[0], s.quat[1], s.quat[2], s.quat[3]); }

class FiveAxisRobot final : public Robot {
 public:
  explicit FiveAxisRobot(const FiveAxisConfig& c) : k_(c) {}
  int32_t n_joints() const override { return 5; }
  bool solve(const StateIn& s, const TargetIn& t, double* angle, bool* reachable, double* clamp) const override {
    const FiveAxisSolution sol = k_.solve_world(Eigen::Vector3d(s.pos), quat(s), Eigen::Vector3d(t.pos),
                                                Eigen::Vector3d(t.axis));
    if (sol.status != SolveStatus::kOk) return false;
    for (int i = 0; i < 5; ++i) angle[i] = sol.joints[i];
    *reachable = sol.reachable;
    *clamp = sol.clamp_dist_m;
    return true;
  }
  bool within_limits(const double* a) const override { return finite(a, 5) && k_.within_limits(a); }
  void rest(double* a) const override {
    // Platform at the workspace centre, tool straight ahead.
    k_.delta().inverse(k_.config().sphere.centre_m, a);
    straight_tool(a);
  }
  bool retract(double* a) const override {
    // The platform back at retract_m (checked reachable when the config was loaded), tool straight.
    if (k_.delta().inverse(k_.config().retract_m, a) != DeltaStatus::kOk) return false;
    straight_tool(a);
    return within_limits(a);
  }

 private:
  // pitch and yaw 0 (the tool along the platform's axis), or the nearest limit if 0 is outside one
  void straight_tool(double* a) const {
    a[3] = std::fmin(std::fmax(0.0, k_.config().tool.pitch_min_rad), k_.config().tool.pitch_max_rad);
    a[4] = std::fmin(std::fmax(0.0, k_.config().tool.yaw_min_rad), k_.config().tool.yaw_max_rad);
  }

  FiveAxisKinematics k_;
};

class SingleAxisRobot final : public Robot {
 public:
  explicit SingleAxisRobot(const SingleAxisConfig& c) : k_(c) {}
  int32_t n_joints() const override { return 1; }
  bool solve(const StateIn& s, const TargetIn& t, double* angle, bool* reachable, double* clamp) const override {
    const SingleAxisSolution sol = k_.solve_world(Eigen::Vector3d(s.pos), quat(s), Eigen::Vector3d(t.pos),
                                                  Eigen::Vector3d(t.axis));
    if (!sol.valid) return false;
    angle[0] = sol.pos_m;
    *reachable = sol.reachable;
    *clamp = sol.clamp_dist_m;
    return true;
  }
  bool within_limits(const double* a) const override { return std::isfinite(a[0]) && k_.within_limits(a[0]); }
  void rest(double* a) const override { a[0] = 0.0; }
  bool retract(double*) const override { return false; }   // the firmware's watchdog closes the valve

 private:
  SingleAxisKinematics k_;
};

}  // namespace

const char* state_problem(const StateIn& s) {
  if (!finite(s.pos, 3)) return "position not finite";
  if (!within_world(s.pos)) return "position beyond 10 km (1e4 m) of the world origin on some axis";
  if (!finite(s.quat, 4)) return "quaternion not finite";
  const double qn2 = s.quat[0] * s.quat[0] + s.quat[1] * s.quat[1] + s.quat[2] * s.quat[2] + s.quat[3] * s.quat[3];
  if (!(qn2 > 0.25 && qn2 < 4.0)) return "quaternion norm squared outside (0.25, 4)";
  return nullptr;
}

const char* target_problem(const TargetIn& t) {
  if (!finite(t.pos, 3)) return "position not finite";
  if (!within_world(t.pos)) return "position beyond 10 km (1e4 m) of the world origin on some axis";
  if (!finite(t.axis, 3)) return "axis not finite";
  const double n2 = t.axis[0] * t.axis[0] + t.axis[1] * t.axis[1] + t.axis[2] * t.axis[2];
  if (!(n2 > 1e-12) || !std::isfinite(n2)) return "axis of zero length";
  return nullptr;
}

std::unique_ptr<Robot> make_five_axis(const FiveAxisConfig& cfg) { return std::make_unique<FiveAxisRobot>(cfg); }
std::unique_ptr<Robot> make_single_axis(const SingleAxisConfig& cfg) { return std::make_unique<SingleAxisRobot>(cfg); }

IkProcessor::IkProcessor(std::unique_ptr<Robot> robot, const ProcessConfig& cfg) : robot_(std::move(robot)), cfg_(cfg) {
  robot_->rest(last_);
}

bool IkProcessor::on_target(const TargetIn& t) {
  ++c_.target_in;
  if (target_problem(t)) {
    ++c_.target_rejected;
    target_bad_ = true;
    return false;
  }
  if (t.utime <= stale_before_) {
    ++c_.target_before_loss;   // well formed, but made for a pose from before the loss
    return true;
  }
  target_ = t;
  have_target_ = true;
  target_bad_ = false;
  return true;
}

CmdOut IkProcessor::hold(int64_t utime, CmdStatus why) {
  CmdOut o;
  o.utime = utime;
  o.n = robot_->n_joints();
  for (int i = 0; i < o.n; ++i) o.angle[i] = last_[i];
  o.reachable = false;
  o.clamp_dist_m = 0.0;
  o.tool_on = false;
  o.status = why;
  if (why == kCmdHoldNoTarget) ++c_.hold_no_target;
  else if (why == kCmdHoldStale) ++c_.hold_stale;
  else ++c_.hold_invalid;
  ++c_.cmd_out;
  return o;
}

bool IkProcessor::on_clock(int64_t utime, CmdOut* out) {
  ++c_.clock_in;
  if (cfg_.pose_timeout_s <= 0 || last_state_utime_ == INT64_MIN) return false;
  // Measured on the clock alone, from its first message after the last state: the state's own stamps
  // are another device's clock mapped to the bus (the IMU's), and an offset between the two must not
  // hide a loss or fake one.
  if (state_since_clock_) {
    state_since_clock_ = false;
    clock_at_state_ = utime;
    return false;
  }
  if ((utime - clock_at_state_) * 1e-6 <= cfg_.pose_timeout_s) return false;
  if (!lost_) {
    lost_ = true;
    ++c_.pose_lost;
    stale_before_ = last_state_utime_;
    have_target_ = false;
    double a[kMaxJoints];
    if (robot_->retract(a))
      for (int i = 0; i < robot_->n_joints(); ++i) last_[i] = a[i];
  }
  ++c_.retract_out;
  *out = hold(utime, kCmdHoldStale);
  return true;
}

CmdOut IkProcessor::on_state(const StateIn& s) {
  ++c_.state_in;
  lost_ = false;
  state_since_clock_ = true;
  if (state_problem(s)) {
    ++c_.state_rejected;
    return hold(s.utime, kCmdHoldStale);
  }
  if (s.utime <= last_state_utime_) {
    ++c_.state_out_of_order;
    return hold(s.utime, kCmdHoldStale);
  }
  last_state_utime_ = s.utime;
  const bool uncertain = !finite(s.pos_std, 3) || std::fmax(std::fmax(s.pos_std[0], s.pos_std[1]), s.pos_std[2]) > cfg_.max_pos_std_m;
  if (s.status == kStateInitialising || s.status == kStateReset || uncertain ||
      (s.status == kStateMocapStale && cfg_.hold_on_mocap_stale) ||
      (s.status != kStateOk && s.status != kStateMocapStale)) {
    ++c_.state_not_ok;
    return hold(s.utime, kCmdHoldStale);
  }
  if (target_bad_) return hold(s.utime, kCmdHoldInvalid);
  if (!have_target_) return hold(s.utime, kCmdHoldNoTarget);
  if (cfg_.target_timeout_s > 0 && (s.utime - target_.utime) * 1e-6 > cfg_.target_timeout_s)
    return hold(s.utime, kCmdHoldNoTarget);

  CmdOut o;
  o.utime = s.utime;
  o.n = robot_->n_joints();
  if (!robot_->solve(s, target_, o.angle, &o.reachable, &o.clamp_dist_m)) {
    ++c_.unsolvable;
    return hold(s.utime, kCmdHoldInvalid);
  }
  // Final guard: whatever happened above, never command NaN or outside the limits.
  if (!robot_->within_limits(o.angle) || !std::isfinite(o.clamp_dist_m)) {
    ++c_.guard_tripped;
    return hold(s.utime, kCmdHoldInvalid);
  }
  for (int i = 0; i < o.n; ++i) last_[i] = o.angle[i];
  o.tool_on = target_.tool_on;
  o.status = kCmdOk;
  if (!o.reachable) ++c_.clamped;
  ++c_.cmd_out;
  return o;
}

}  // namespace hhr::ik
