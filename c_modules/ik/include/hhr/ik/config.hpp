// Loading config/robots/{five_axis,single_axis}.toml into the kinematics
// structs, with `--set section.key=value` overrides. Used by the hhr-ik main
// and the tests; the kinematics themselves never read files.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "hhr/config.hpp"
#include "hhr/ik/five_axis.hpp"
#include "hhr/ik/motor.hpp"
#include "hhr/ik/single_axis.hpp"

namespace hhr::ik {

// A config that cannot be used; what() names the file and the key (the
// common reader's message, hhr/config.hpp).
using ConfigError = hhr::config::ConfigError;

struct ProcessConfig {
  std::string state_channel = "STATE_ROBOT";
  std::string target_channel = "EE_TARGET";
  std::string cmd_channel = "JOINT_CMD";
  double max_pos_std_m = 0.02;      // hold when the ESKF's position std (any axis) exceeds this
  bool hold_on_mocap_stale = false; // hold whenever the ESKF says mocap is stale
  double target_timeout_s = 0.0;    // > 0: hold when the target is older than this (bus time); 0: never
  int rt_priority = 0;              // SCHED_FIFO priority to ask for (1-99), 0 = normal scheduling
  // The pose watch: the drives' feedback is the clock by which a pose that stopped coming is noticed
  // (with no STATE_ROBOT there is no other bus time). > 0: once a state has been seen and none has come
  // for this long of the clock channel's time, every clock message gets a command that retracts the tool
  // (five-axis: [workspace] retract_m) with the tool off; 0: off.
  std::string clock_channel = "JOINT_STATE";
  double pose_timeout_s = 0.0;
};

struct FiveAxisFile {
  FiveAxisConfig kin;
  MotorConfig motor;
  ProcessConfig process;
};

struct SingleAxisFile {
  SingleAxisConfig kin;
  ProcessConfig process;
};

// Rotation from roll, pitch, yaw (rad), R = Rz(yaw) Ry(pitch) Rx(roll).
Eigen::Matrix3d rpy_to_matrix(double roll, double pitch, double yaw);

// Which robot a file describes (its top-level `robot` key).
std::string robot_kind(const std::string& path);

FiveAxisFile load_five_axis(const std::string& path, const std::vector<std::string>& overrides = {});
SingleAxisFile load_single_axis(const std::string& path, const std::vector<std::string>& overrides = {});

}  // namespace hhr::ik
