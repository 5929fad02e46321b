// The five-axis drawing robot: delta stage + pitch stage + yaw stage (thesis
// ch. 3.3, eq. 3.8-3.15), solved exactly in closed form. Pure: no I/O, no heap.
//
// Chain (all offsets are parameters, see config/robots/five_axis.toml):
//   body B --T_body_delta--> delta base D --delta--> platform P (translation only)
//   --platform_to_pitch--> pitch axis, rotate R_y(pitch) about D's +y
//   --pitch_to_yaw-------> yaw axis,  rotate R_x(-yaw), i.e. +yaw about the
//                          pitched frame's -x (the body's "up" at rest)
//   --yaw_to_tip---------> tool tip; tool axis = +z of the tool frame.
// So the tool axis in D is a(p, y) = (cos y sin p, sin y, cos y cos p), and
// pitch = atan2(a_x, a_z), yaw = asin(a_y) invert it exactly (the thesis's
// generic Euler decomposition did not match its pitch-then-yaw chain). Roll
// about the tool axis is free (eq. 3.10's redundant roll): the tasks are
// roll-invariant, so it is simply not constrained.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hhr/ik/delta.hpp"

namespace hhr::ik {

struct ToolGeometry {
  Eigen::Vector3d platform_to_pitch_m{0.0, 0.0, 0.015};  // platform centre -> pitch axis, frame D
  Eigen::Vector3d pitch_to_yaw_m{0.0, 0.0, 0.020};       // pitch axis -> yaw axis, pitched frame
  Eigen::Vector3d yaw_to_tip_m{0.0, 0.0, 0.060};         // yaw axis -> tool tip, tool frame
  double pitch_min_rad = -15.0 * M_PI / 180.0, pitch_max_rad = 35.0 * M_PI / 180.0;
  double yaw_min_rad = -60.0 * M_PI / 180.0, yaw_max_rad = 60.0 * M_PI / 180.0;
};

// eq. 3.13-3.15: the platform is kept inside a sphere about the envelope centre.
struct WorkspaceSphere {
  Eigen::Vector3d centre_m{0.0, 0.0, 0.16};  // D_c in frame D
  double radius_m = 0.07;                    // R; <= 0 disables the sphere (joint limits only)
};

struct FiveAxisConfig {
  Eigen::Isometry3d T_body_delta = Eigen::Isometry3d::Identity();  // maps delta-base coords to body coords
  DeltaGeometry delta;
  ToolGeometry tool;
  WorkspaceSphere sphere;
  // Where the platform goes when the pose is lost (hhr-ik's pose watch), frame D: back from D_c
  // towards the base, behind the sphere, so the tool leaves any target along its own axis.
  Eigen::Vector3d retract_m{0.0, 0.0, 0.06};
};

enum class SolveStatus : int {
  kOk = 0,             // joints valid (possibly clamped: see reachable)
  kInvalidInput = 1,   // non-finite input, zero axis, bad quaternion
  kNoSolution = 2,     // could not find any valid pose (should not happen with a sane config)
};

struct FiveAxisSolution {
  double joints[5] = {0, 0, 0, 0, 0};  // alpha1, alpha2, alpha3, pitch, yaw (rad)
  SolveStatus status = SolveStatus::kInvalidInput;
  bool reachable = false;      // target met exactly (no clamping)
  double clamp_dist_m = 0.0;   // |achieved tip - target tip|
  double clamp_rot_rad = 0.0;  // angle between achieved and target tool axis
  double conditioning = 0.0;   // delta conditioning at the solution (see DeltaKinematics)
};

class FiveAxisKinematics {
 public:
  explicit FiveAxisKinematics(const FiveAxisConfig& cfg);

  // Target in the delta base frame D: tip position (m) and tool axis (any
  // length > 1e-9, normalised here). Clamps orientation to the servo ranges
  // (closest direction), then the platform into the sphere (eq. 3.13-3.15),
  // then, if the delta's joint ranges still refuse, along the segment towards
  // the sphere centre to the boundary of the joint-limited region.
  FiveAxisSolution solve_delta(const Eigen::Vector3d& tip_d, const Eigen::Vector3d& axis_d) const;

  // Target in the world, with the body pose (from STATE_ROBOT: body -> world).
  // eq. 3.8-3.9: the target is taken into the delta base frame first.
  FiveAxisSolution solve_world(const Eigen::Vector3d& body_pos_w, const Eigen::Quaterniond& q_world_body,
                               const Eigen::Vector3d& tip_w, const Eigen::Vector3d& axis_w) const;

  // Joints -> tool tip and unit axis in frame D. False if the delta FK fails.
  bool forward(const double joints[5], Eigen::Vector3d* tip_d, Eigen::Vector3d* axis_d) const;

  // Pitch/yaw limits and delta limits; all finite.
  bool within_limits(const double joints[5]) const;

  // Tool axis (frame D) -> (pitch, yaw), exact inverse of the chain, unclamped.
  static void axis_to_pitch_yaw(const Eigen::Vector3d& unit_axis_d, double* pitch, double* yaw);
  // Closest tool direction inside the servo box (pitch, yaw in place).
  void clamp_pitch_yaw(double* pitch, double* yaw) const;

  const DeltaKinematics& delta() const { return delta_; }
  const FiveAxisConfig& config() const { return cfg_; }

 private:
  // Tip minus platform centre for a given pitch/yaw (sines and cosines given).
  Eigen::Vector3d tip_offset(double cp, double sp, double cy, double sy) const;
  // Largest t in [0, 1] with centre + t (p - centre) accepted by the delta IK.
  bool bisect_to_limits(const Eigen::Vector3d& centre, const Eigen::Vector3d& p, Eigen::Vector3d* out) const;

  FiveAxisConfig cfg_;
  DeltaKinematics delta_;
  Eigen::Matrix3d R_body_delta_;
  Eigen::Vector3d t_body_delta_;
};

}  // namespace hhr::ik
