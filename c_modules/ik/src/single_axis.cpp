#include "hhr/ik/single_axis.hpp"

#include <algorithm>
#include <cmath>

namespace hhr::ik {

SingleAxisSolution SingleAxisKinematics::solve_nozzle(const Eigen::Vector3d& tip, const Eigen::Vector3d& axis) const {
  SingleAxisSolution sol;
  if (!tip.allFinite() || !axis.allFinite()) return sol;
  const double half = 0.5 * cfg_.stroke_m;
  sol.pos_m = std::clamp(tip.z(), -half, half);
  sol.along_clamp_m = tip.z() - sol.pos_m;
  sol.out_of_plane_m = Eigen::Vector2d(tip.x(), tip.y());
  sol.clamp_dist_m = (tip - forward(sol.pos_m)).norm();
  sol.reachable = sol.clamp_dist_m <= cfg_.on_line_tol_m;
  const double n = axis.norm();
  sol.axis_err_rad = n > 1e-9 ? std::acos(std::clamp(axis.x() / n, -1.0, 1.0)) : std::nan("");
  sol.valid = true;
  return sol;
}

SingleAxisSolution SingleAxisKinematics::solve_world(const Eigen::Vector3d& body_pos_w, const Eigen::Quaterniond& q_wb,
                                                     const Eigen::Vector3d& tip_w, const Eigen::Vector3d& axis_w) const {
  const double qn = q_wb.norm();
  if (!body_pos_w.allFinite() || !std::isfinite(qn) || qn < 0.5 || qn > 2.0) return SingleAxisSolution{};
  const Eigen::Matrix3d R_wb = Eigen::Quaterniond(q_wb.coeffs() / qn).toRotationMatrix();
  const Eigen::Matrix3d R_wn = R_wb * cfg_.T_body_nozzle.linear();
  const Eigen::Vector3d p_wn = body_pos_w + R_wb * cfg_.T_body_nozzle.translation();
  return solve_nozzle(R_wn.transpose() * (tip_w - p_wn), R_wn.transpose() * axis_w);
}

}  // namespace hhr::ik
