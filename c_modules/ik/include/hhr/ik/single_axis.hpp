// The single-axis spraying robot (thesis ch. 3.2): a nozzle on a linear
// gantry. Pure: no I/O, no heap.
//
// Nozzle frame N (eq. 3.6/3.7, found by `hhr calibrate single-axis`): origin
// at the nozzle when the gantry is at the centre of its stroke; +x forward,
// the direction the nozzle sprays; +z up, the gantry's direction of travel;
// +y = z x x, left. The gantry position s (m) moves the nozzle to s * z_N,
// s in [-stroke/2, +stroke/2].
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace hhr::ik {

struct SingleAxisConfig {
  Eigen::Isometry3d T_body_nozzle = Eigen::Isometry3d::Identity();  // maps nozzle-frame coords to body coords
  double stroke_m = 0.150;        // 150 mm (v1) or 200 mm (v2, v3)
  double on_line_tol_m = 0.002;   // a target this close to the reachable segment counts as reachable
};

struct SingleAxisSolution {
  bool valid = false;          // false on non-finite input or a bad quaternion
  double pos_m = 0.0;          // gantry position, clamped to the stroke
  bool reachable = false;      // |target - achieved| <= on_line_tol_m
  double clamp_dist_m = 0.0;   // |target - achieved nozzle position| (3D)
  double along_clamp_m = 0.0;  // how far the target lies beyond the stroke along z_N (0 inside)
  Eigen::Vector2d out_of_plane_m{0.0, 0.0};  // target minus nozzle line in (x_N, y_N): what the user must correct
  double axis_err_rad = 0.0;   // angle between the nozzle (+x_N) and the target axis; nan if no axis given
};

class SingleAxisKinematics {
 public:
  explicit SingleAxisKinematics(const SingleAxisConfig& cfg) : cfg_(cfg) {}

  // Target in the nozzle frame N.
  SingleAxisSolution solve_nozzle(const Eigen::Vector3d& tip_n, const Eigen::Vector3d& axis_n) const;
  // Target in the world with the body pose (STATE_ROBOT, body -> world).
  SingleAxisSolution solve_world(const Eigen::Vector3d& body_pos_w, const Eigen::Quaterniond& q_world_body,
                                 const Eigen::Vector3d& tip_w, const Eigen::Vector3d& axis_w) const;
  // Gantry position -> nozzle position in N.
  Eigen::Vector3d forward(double pos_m) const { return Eigen::Vector3d(0.0, 0.0, pos_m); }
  bool within_limits(double pos_m) const { return pos_m >= -0.5 * cfg_.stroke_m && pos_m <= 0.5 * cfg_.stroke_m; }

  const SingleAxisConfig& config() const { return cfg_; }

 private:
  SingleAxisConfig cfg_;
};

}  // namespace hhr::ik
