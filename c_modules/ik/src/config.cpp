// config/robots/{five_axis,single_axis}.toml: the keys of each robot, read by
// the common checked-TOML reader (hhr/config.hpp, c_modules/common); the
// checks that span keys follow the load.
#include "hhr/ik/config.hpp"

#include <cmath>
#include <set>

namespace hhr::ik {

namespace {

namespace cfg = hhr::config;

constexpr double kDeg = M_PI / 180.0;

[[noreturn]] void fail(const std::string& path, const std::string& key, const std::string& why) {
  throw ConfigError(cfg::error(path, key, why));
}
void check(bool ok, const std::string& path, const std::string& key, const std::string& why) {
  if (!ok) fail(path, key, why);
}

// A rigid mount: [section] translation_m, rpy_deg (file units; converted by to_pose).
struct PoseKeys {
  double translation_m[3] = {0, 0, 0};
  double rpy_deg[3] = {0, 0, 0};
  void add(std::vector<cfg::Key>& ks, const std::string& section, const std::string& what) {
    ks.push_back(cfg::numbers(section + ".translation_m", translation_m, 3, what + " origin in the body frame, m"));
    ks.push_back(cfg::numbers(section + ".rpy_deg", rpy_deg, 3,
                              what + " orientation in the body frame, roll pitch yaw (R = Rz Ry Rx), deg"));
  }
  Eigen::Isometry3d to_pose() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = rpy_to_matrix(rpy_deg[0] * kDeg, rpy_deg[1] * kDeg, rpy_deg[2] * kDeg);
    T.translation() = Eigen::Vector3d(translation_m[0], translation_m[1], translation_m[2]);
    return T;
  }
};

void process_keys(std::vector<cfg::Key>& ks, ProcessConfig& p) {
  ks.push_back(cfg::string("process.state_channel", p.state_channel, "state input channel (hhr.state2_t)"));
  ks.push_back(cfg::string("process.target_channel", p.target_channel, "target input channel (hhr.ee_target2_t)"));
  ks.push_back(cfg::string("process.cmd_channel", p.cmd_channel, "command output channel (hhr.joint_cmd2_t)"));
  ks.push_back(cfg::number("process.max_pos_std_m", p.max_pos_std_m,
                           "hold when the ESKF's position std (any axis) exceeds this, m"));
  ks.push_back(cfg::boolean("process.hold_on_mocap_stale", p.hold_on_mocap_stale,
                            "hold whenever the ESKF says mocap is stale"));
  ks.push_back(cfg::number("process.target_timeout_s", p.target_timeout_s,
                           "hold when the target is older than this (bus time), s; 0: never"));
  ks.push_back(cfg::integer("process.rt_priority", p.rt_priority,
                            "SCHED_FIFO priority (1-99) if the machine permits it, 0: normal scheduling"));
  ks.push_back(cfg::string("process.clock_channel", p.clock_channel,
                           "the drives' feedback (hhr.joint_state2_t): the bus time by which a lost pose is noticed"));
  ks.push_back(cfg::number("process.pose_timeout_s", p.pose_timeout_s,
                           "no STATE_ROBOT for this long of clock_channel time: retract the tool, s; 0: off"));
}

void check_process(const ProcessConfig& p, const std::string& path) {
  check(p.max_pos_std_m > 0, path, "process.max_pos_std_m", "must be > 0");
  check(p.target_timeout_s >= 0, path, "process.target_timeout_s", "must be >= 0");
  check(p.rt_priority >= 0 && p.rt_priority <= 99, path, "process.rt_priority", "must be an integer 0..99");
  check(p.pose_timeout_s >= 0, path, "process.pose_timeout_s", "must be >= 0 (0: off)");
  check(p.pose_timeout_s == 0 || !p.clock_channel.empty(), path, "process.clock_channel",
        "must name the drives' feedback channel when pose_timeout_s > 0");
}

// Loads the keys, then checks the file's `robot` names this robot.
void load(const std::string& path, const std::vector<std::string>& overrides, std::vector<cfg::Key>& ks,
          const std::string& kind) {
  std::string robot;
  ks.push_back(cfg::string("robot", robot, "which robot the file describes (five_axis | single_axis)"));
  std::set<std::string> given;
  if (std::string e = cfg::load(path, overrides, ks, &given); !e.empty()) throw ConfigError(e);
  if (!given.count("robot")) fail(path, "robot", "missing (expected \"" + kind + "\")");
  if (robot != kind) fail(path, "robot", "is \"" + robot + "\", expected \"" + kind + "\"");
}

}  // namespace

Eigen::Matrix3d rpy_to_matrix(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

std::string robot_kind(const std::string& path) {
  std::string kind;
  if (std::string e = cfg::peek_string(path, "robot", kind); !e.empty()) throw ConfigError(e);
  return kind;
}

FiveAxisFile load_five_axis(const std::string& path, const std::vector<std::string>& overrides) {
  FiveAxisFile f;
  DeltaGeometry& g = f.kin.delta;
  ToolGeometry& tool = f.kin.tool;
  MotorConfig& m = f.motor;
  PoseKeys mount;
  double belt_teeth_arm = 89, belt_teeth_motor = 24;
  std::vector<cfg::Key> ks;
  mount.add(ks, "mount", "delta base frame D:");
  ks.push_back(cfg::number("delta.base_side_m", g.base_side_m, "base triangle side (motor axes along the edges), m"));
  ks.push_back(cfg::number("delta.effector_side_m", g.effector_side_m, "effector triangle side, m"));
  ks.push_back(cfg::number("delta.upper_arm_m", g.upper_arm_m, "upper arm length L_A, m"));
  ks.push_back(cfg::number("delta.forearm_m", g.forearm_m, "forearm length L_B, m"));
  ks.push_back(cfg::number("delta.alpha_min_deg", g.alpha_min_rad, "upper arm angle lower limit, deg", kDeg));
  ks.push_back(cfg::number("delta.alpha_max_deg", g.alpha_max_rad, "upper arm angle upper limit, deg", kDeg));
  ks.push_back(cfg::number("delta.parallelogram_min_deg", g.parallelogram_min_rad,
                           "least forearm angle from its elbow hinge axis, deg", kDeg));
  ks.push_back(cfg::number("delta.min_conditioning", g.min_conditioning,
                           "refuse poses closer than this to a singularity, 0..1"));
  ks.push_back(cfg::numbers("tool.platform_to_pitch_m", tool.platform_to_pitch_m.data(), 3,
                            "platform centre -> pitch axis, frame D, m"));
  ks.push_back(cfg::numbers("tool.pitch_to_yaw_m", tool.pitch_to_yaw_m.data(), 3, "pitch axis -> yaw axis, pitched frame, m"));
  ks.push_back(cfg::numbers("tool.yaw_to_tip_m", tool.yaw_to_tip_m.data(), 3, "yaw axis -> tool tip, tool frame, m"));
  ks.push_back(cfg::number("tool.pitch_min_deg", tool.pitch_min_rad, "pitch lower limit, deg", kDeg));
  ks.push_back(cfg::number("tool.pitch_max_deg", tool.pitch_max_rad, "pitch upper limit, deg", kDeg));
  ks.push_back(cfg::number("tool.yaw_min_deg", tool.yaw_min_rad, "yaw lower limit, deg", kDeg));
  ks.push_back(cfg::number("tool.yaw_max_deg", tool.yaw_max_rad, "yaw upper limit, deg", kDeg));
  ks.push_back(cfg::numbers("workspace.centre_m", f.kin.sphere.centre_m.data(), 3, "workspace sphere centre D_c, frame D, m"));
  ks.push_back(cfg::number("workspace.radius_m", f.kin.sphere.radius_m, "workspace sphere radius R, m; <= 0 disables it"));
  ks.push_back(cfg::numbers("workspace.retract_m", f.kin.retract_m.data(), 3,
                            "platform position the tool is retracted to when the pose is lost, frame D, m"));
  ks.push_back(cfg::number("motor.counts_per_rev", m.counts_per_rev, "encoder counts per motor revolution"));
  ks.push_back(cfg::number("motor.belt_teeth_arm", belt_teeth_arm, "belt teeth on the arm pulley"));
  ks.push_back(cfg::number("motor.belt_teeth_motor", belt_teeth_motor, "belt teeth on the motor pulley"));
  ks.push_back(cfg::numbers("motor.zero_counts", m.zero_counts, 3, "encoder counts at alpha = 0, per arm"));
  ks.push_back(cfg::numbers("motor.direction", m.direction, 3, "+1 or -1 per arm: counts increase with alpha or against it"));
  process_keys(ks, f.process);
  load(path, overrides, ks, "five_axis");

  f.kin.T_body_delta = mount.to_pose();
  check(g.base_side_m > 0, path, "delta.base_side_m", "must be > 0");
  check(g.effector_side_m > 0, path, "delta.effector_side_m", "must be > 0");
  check(g.upper_arm_m > 0, path, "delta.upper_arm_m", "must be > 0");
  check(g.forearm_m > 0, path, "delta.forearm_m", "must be > 0");
  check(g.alpha_min_rad < g.alpha_max_rad, path, "delta.alpha_max_deg", "must exceed alpha_min_deg");
  check(g.parallelogram_min_rad >= 0 && g.parallelogram_min_rad < M_PI / 2, path, "delta.parallelogram_min_deg",
        "must be in [0, 90)");
  check(g.min_conditioning >= 0 && g.min_conditioning < 1, path, "delta.min_conditioning", "must be in [0, 1)");
  check(tool.pitch_min_rad <= tool.pitch_max_rad && tool.pitch_min_rad > -M_PI && tool.pitch_max_rad < M_PI, path,
        "tool.pitch_max_deg", "need -180 < pitch_min_deg <= pitch_max_deg < 180");
  check(tool.yaw_min_rad <= tool.yaw_max_rad && tool.yaw_min_rad > -M_PI / 2 && tool.yaw_max_rad < M_PI / 2, path,
        "tool.yaw_max_deg", "need -90 < yaw_min_deg <= yaw_max_deg < 90 (yaw = +-90 is the chain's singularity)");
  {
    double alpha[3], cond;
    DeltaKinematics dk(f.kin.delta);
    const DeltaStatus st = dk.inverse(f.kin.sphere.centre_m, alpha, &cond);
    check(st == DeltaStatus::kOk, path, "workspace.centre_m",
          std::string("the workspace centre must be reachable by the delta (it is: ") + to_string(st) + ")");
    const DeltaStatus rs = dk.inverse(f.kin.retract_m, alpha, &cond);
    check(rs == DeltaStatus::kOk, path, "workspace.retract_m",
          std::string("the retract position must be reachable by the delta (it is: ") + to_string(rs) + ")");
  }
  check(m.counts_per_rev > 0, path, "motor.counts_per_rev", "must be > 0");
  check(belt_teeth_arm > 0 && belt_teeth_motor > 0, path, "motor.belt_teeth_arm", "tooth counts must be > 0");
  m.reduction = belt_teeth_arm / belt_teeth_motor;
  for (int i = 0; i < 3; ++i)
    check(m.direction[i] == 1.0 || m.direction[i] == -1.0, path, "motor.direction", "each entry must be 1 or -1");
  check_process(f.process, path);
  return f;
}

SingleAxisFile load_single_axis(const std::string& path, const std::vector<std::string>& overrides) {
  SingleAxisFile f;
  PoseKeys nozzle;
  std::vector<cfg::Key> ks;
  nozzle.add(ks, "nozzle", "nozzle frame:");
  ks.push_back(cfg::number("gantry.stroke_m", f.kin.stroke_m, "gantry travel, m"));
  ks.push_back(cfg::number("gantry.on_line_tol_m", f.kin.on_line_tol_m,
                           "a target this close to the reachable segment counts as reachable, m"));
  process_keys(ks, f.process);
  load(path, overrides, ks, "single_axis");
  f.kin.T_body_nozzle = nozzle.to_pose();
  check(f.kin.stroke_m > 0, path, "gantry.stroke_m", "must be > 0");
  check(f.kin.on_line_tol_m >= 0, path, "gantry.on_line_tol_m", "must be >= 0");
  check_process(f.process, path);
  return f;
}

}  // namespace hhr::ik
