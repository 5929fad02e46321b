// What hhr-ik does with each message, without LCM: validate inputs, solve for
// the latest target at every state sample, hold the last valid command when
// the state is stale or the target missing/malformed/unsolvable, and never
// emit a non-finite or out-of-limit command. The main only copies message
// fields in and out (so this is what the unit tests exercise).
#pragma once

#include <cstdint>
#include <memory>

#include "hhr/ik/config.hpp"

namespace hhr::ik {

// Values match hhr::state2_t::STATUS_* and hhr::joint_cmd2_t::STATUS_* (the main
// static_asserts it).
enum StateStatus : int8_t { kStateInitialising = 0, kStateOk = 1, kStateMocapStale = 2, kStateReset = 3 };
enum CmdStatus : int8_t { kCmdOk = 0, kCmdHoldNoTarget = 1, kCmdHoldStale = 2, kCmdHoldInvalid = 3 };

struct StateIn {
  int64_t utime = 0;
  double pos[3] = {0, 0, 0};
  double quat[4] = {1, 0, 0, 0};  // w, x, y, z; body -> world
  double pos_std[3] = {0, 0, 0};
  int8_t status = kStateOk;
};

struct TargetIn {
  int64_t utime = 0;
  double pos[3] = {0, 0, 0};
  double axis[3] = {1, 0, 0};
  bool tool_on = false;
};

constexpr int kMaxJoints = 5;

// Positions farther than this from the world origin on any axis are not
// physical (a mocap volume is a few metres) and would overflow the arithmetic:
// a state or target beyond it is rejected like a non-finite one.
constexpr double kMaxCoordM = 1e4;

// Why a message cannot be used, or nullptr if it can. The text names the
// limit that was hit, for RIG_STATUS and the README's rule table.
const char* state_problem(const StateIn& s);
const char* target_problem(const TargetIn& t);

struct CmdOut {
  int64_t utime = 0;
  int32_t n = 0;
  double angle[kMaxJoints] = {0, 0, 0, 0, 0};
  bool reachable = false;
  double clamp_dist_m = 0.0;
  bool tool_on = false;
  int8_t status = kCmdHoldNoTarget;
};

struct Counters {
  int64_t state_in = 0, target_in = 0, cmd_out = 0;
  int64_t state_rejected = 0;   // non-finite pose, bad quaternion
  int64_t state_not_ok = 0;     // initialising / reset / too uncertain / mocap stale (if configured)
  int64_t state_out_of_order = 0;
  int64_t target_rejected = 0;  // NaN/inf or zero axis
  int64_t hold_no_target = 0, hold_stale = 0, hold_invalid = 0;
  int64_t clamped = 0;          // commands whose target was pulled into the workspace
  int64_t unsolvable = 0;       // targets the solver could not place at all
  int64_t guard_tripped = 0;    // a solved command failed the final limit check (must stay 0)
  int64_t clock_in = 0;         // messages of the pose watch's clock (the drives' feedback)
  int64_t pose_lost = 0;        // times the pose stopped coming for pose_timeout_s (the tool was retracted)
  int64_t retract_out = 0;      // commands sent for a lost pose (one per clock message while it lasts)
  int64_t target_before_loss = 0;  // targets ignored because they answer a state from before the loss
};

// One robot's kinematics behind the processor.
class Robot {
 public:
  virtual ~Robot() = default;
  virtual int32_t n_joints() const = 0;
  // Returns false if no valid command could be produced.
  virtual bool solve(const StateIn& s, const TargetIn& t, double* angle, bool* reachable, double* clamp) const = 0;
  virtual bool within_limits(const double* angle) const = 0;
  // Safe command before any valid solution (workspace centre, tool straight / gantry centre).
  virtual void rest(double* angle) const = 0;
  // The command for a lost pose: the tool drawn back from the work in the robot's own frame (true),
  // or false where the robot has no such posture (it holds where it is, tool off).
  virtual bool retract(double* angle) const = 0;
};

std::unique_ptr<Robot> make_five_axis(const FiveAxisConfig& cfg);
std::unique_ptr<Robot> make_single_axis(const SingleAxisConfig& cfg);

class IkProcessor {
 public:
  IkProcessor(std::unique_ptr<Robot> robot, const ProcessConfig& cfg);

  // A target message; false (and counted) if malformed. A malformed target
  // replaces the previous one: commands hold until a valid target arrives.
  // target_problem() says why.
  bool on_target(const TargetIn& t);
  // A state message: the command to publish for it (always finite, in limits).
  CmdOut on_state(const StateIn& s);
  // A message of the pose watch's clock (the drives' feedback, bus time utime). True, with the command
  // to publish in *out, when a state has been seen and none has come for more than pose_timeout_s of
  // this clock (from its first message after the last state, so only the clock's own stamps are
  // compared, never the state's, which come from the IMU's clock): the tool is
  // retracted (Robot::retract) with the tool off, status HOLD_STALE, and later holds keep that posture.
  // From then on a target answering a state from before the loss is ignored (counted): IK solves
  // again only for a target the planner made after the pose came back.
  bool on_clock(int64_t utime, CmdOut* out);
  bool pose_lost() const { return lost_; }

  const Counters& counters() const { return c_; }
  const Robot& robot() const { return *robot_; }

 private:
  CmdOut hold(int64_t utime, CmdStatus why);

  std::unique_ptr<Robot> robot_;
  ProcessConfig cfg_;
  Counters c_;
  TargetIn target_;
  bool have_target_ = false, target_bad_ = false;
  double last_[kMaxJoints] = {0, 0, 0, 0, 0};
  int64_t last_state_utime_ = INT64_MIN;
  bool lost_ = false;                    // no state for pose_timeout_s of clock time (until the next state)
  bool state_since_clock_ = false;       // a state came after the last clock message
  int64_t clock_at_state_ = 0;           // the first clock message's utime after the last state
  int64_t stale_before_ = INT64_MIN;     // targets stamped at or before this answer a state before the loss
};

}  // namespace hhr::ik
