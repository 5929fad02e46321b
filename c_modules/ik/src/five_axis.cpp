#include "hhr/ik/five_axis.hpp"

#include <algorithm>
#include <cmath>

namespace hhr::ik {

namespace {
bool finite3(const Eigen::Vector3d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }
}  // namespace

FiveAxisKinematics::FiveAxisKinematics(const FiveAxisConfig& cfg)
    : cfg_(cfg), delta_(cfg.delta), R_body_delta_(cfg.T_body_delta.linear()), t_body_delta_(cfg.T_body_delta.translation()) {}

void FiveAxisKinematics::axis_to_pitch_yaw(const Eigen::Vector3d& a, double* pitch, double* yaw) {
  *pitch = std::atan2(a.x(), a.z());
  *yaw = std::atan2(a.y(), std::sqrt(a.x() * a.x() + a.z() * a.z()));
}

void FiveAxisKinematics::clamp_pitch_yaw(double* pitch, double* yaw) const {
  const ToolGeometry& t = cfg_.tool;
  // Directions form a longitude (pitch) / latitude (yaw) box. Outside the
  // pitch range the closest direction lies on the limiting meridian, at the
  // foot of the great-circle perpendicular: tan(yaw') = tan(yaw) / cos(dpitch).
  // Pitch is an angle: the nearer limit is the nearer one around the circle
  // (a pitch of -175 deg is 150 deg from +35 but 160 deg from -15).
  if (*pitch < t.pitch_min_rad || *pitch > t.pitch_max_rad) {
    const double to_min = std::remainder(*pitch - t.pitch_min_rad, 2.0 * M_PI);
    const double to_max = std::remainder(*pitch - t.pitch_max_rad, 2.0 * M_PI);
    const bool min_nearer = std::fabs(to_min) <= std::fabs(to_max);
    const double lim = min_nearer ? t.pitch_min_rad : t.pitch_max_rad;
    const double dp = min_nearer ? to_min : to_max;
    *yaw = std::atan2(std::sin(*yaw), std::cos(*yaw) * std::cos(dp));
    *pitch = lim;
  }
  *yaw = std::clamp(*yaw, t.yaw_min_rad, t.yaw_max_rad);
}

Eigen::Vector3d FiveAxisKinematics::tip_offset(double cp, double sp, double cy, double sy) const {
  const ToolGeometry& t = cfg_.tool;
  // R_x(-yaw) * yaw_to_tip, then + pitch_to_yaw, then R_y(pitch), then + platform_to_pitch
  const Eigen::Vector3d& o = t.yaw_to_tip_m;
  const Eigen::Vector3d v(o.x() + t.pitch_to_yaw_m.x(), cy * o.y() + sy * o.z() + t.pitch_to_yaw_m.y(),
                          -sy * o.y() + cy * o.z() + t.pitch_to_yaw_m.z());
  return Eigen::Vector3d(cp * v.x() + sp * v.z(), v.y(), -sp * v.x() + cp * v.z()) + t.platform_to_pitch_m;
}

bool FiveAxisKinematics::bisect_to_limits(const Eigen::Vector3d& centre, const Eigen::Vector3d& p,
                                          Eigen::Vector3d* out) const {
  double alpha[3], cond;
  if (delta_.inverse(centre, alpha, &cond) != DeltaStatus::kOk) return false;
  double lo = 0.0, hi = 1.0;
  const Eigen::Vector3d d = p - centre;
  // 1e-9 m resolution over a ~0.2 m segment: 28 halvings; 40 leaves margin.
  for (int it = 0; it < 40 && (hi - lo) * d.norm() > 1e-10; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (delta_.inverse(centre + mid * d, alpha, &cond) == DeltaStatus::kOk) lo = mid;
    else hi = mid;
  }
  *out = centre + lo * d;
  return true;
}

FiveAxisSolution FiveAxisKinematics::solve_delta(const Eigen::Vector3d& tip, const Eigen::Vector3d& axis_in) const {
  FiveAxisSolution sol;
  const double n = axis_in.norm();
  if (!finite3(tip) || tip.cwiseAbs().maxCoeff() > 1e6 || !std::isfinite(n) || n < 1e-9) return sol;
  const Eigen::Vector3d a = axis_in / n;

  // Orientation: pitch and yaw straight from the tool axis (eq. 3.10, exact).
  double pitch, yaw;
  axis_to_pitch_yaw(a, &pitch, &yaw);
  const double pitch0 = pitch, yaw0 = yaw;
  clamp_pitch_yaw(&pitch, &yaw);
  double cp, sp, cy, sy;
  bool rot_clamped = pitch != pitch0 || yaw != yaw0;
  if (!rot_clamped) {
    // No trig needed: the axis itself holds the sines and cosines.
    const double h = std::sqrt(a.x() * a.x() + a.z() * a.z());
    cy = h; sy = a.y();
    if (h > 0) { cp = a.z() / h; sp = a.x() / h; } else { cp = std::cos(pitch); sp = std::sin(pitch); }
  } else {
    cp = std::cos(pitch); sp = std::sin(pitch); cy = std::cos(yaw); sy = std::sin(yaw);
  }

  // eq. 3.11/3.12: what remains after the rotary stages is the delta's translation.
  const Eigen::Vector3d off = tip_offset(cp, sp, cy, sy);
  const Eigen::Vector3d p_target = tip - off;
  Eigen::Vector3d p = p_target;

  // eq. 3.13-3.15: scale towards D_c onto the sphere of radius R.
  const WorkspaceSphere& ws = cfg_.sphere;
  if (ws.radius_m > 0.0) {
    const Eigen::Vector3d r = p - ws.centre_m;
    const double rn2 = r.squaredNorm();
    if (rn2 > ws.radius_m * ws.radius_m) p = ws.centre_m + (ws.radius_m / std::sqrt(rn2)) * r;
  }
  double cond = 0.0;
  DeltaStatus ds = delta_.inverse(p, sol.joints, &cond);
  if (ds != DeltaStatus::kOk) {
    // Exact limits: the delta's joint ranges, parallelogram and singularity margins.
    Eigen::Vector3d pc;
    if (!bisect_to_limits(ws.centre_m, p, &pc)) { sol.status = SolveStatus::kNoSolution; return sol; }
    p = pc;
    ds = delta_.inverse(p, sol.joints, &cond);
    if (ds != DeltaStatus::kOk) { sol.status = SolveStatus::kNoSolution; return sol; }
  }
  sol.joints[3] = pitch;
  sol.joints[4] = yaw;
  sol.conditioning = cond;
  const Eigen::Vector3d dp = p - p_target;
  const bool pos_clamped = dp.x() != 0.0 || dp.y() != 0.0 || dp.z() != 0.0;
  if (rot_clamped) {
    const Eigen::Vector3d a_hat(cy * sp, sy, cy * cp);
    sol.clamp_rot_rad = std::atan2(a_hat.cross(a).norm(), a_hat.dot(a));
    const Eigen::Vector3d tip_hat = p + off;
    sol.clamp_dist_m = (tip_hat - tip).norm();
  } else {
    sol.clamp_dist_m = dp.norm();
  }
  sol.reachable = !rot_clamped && !pos_clamped;
  sol.status = SolveStatus::kOk;
  return sol;
}

FiveAxisSolution FiveAxisKinematics::solve_world(const Eigen::Vector3d& body_pos_w, const Eigen::Quaterniond& q_wb,
                                                 const Eigen::Vector3d& tip_w, const Eigen::Vector3d& axis_w) const {
  const double qn = q_wb.norm();
  if (!finite3(body_pos_w) || !std::isfinite(qn) || qn < 0.5 || qn > 2.0) return FiveAxisSolution{};
  // eq. 3.8: D_o = B T_B,Do;  eq. 3.9: target in D_o.  x_D = R_bd^T (R_wb^T (x_w - p_wb) - t_bd)
  const Eigen::Matrix3d R_wb = Eigen::Quaterniond(q_wb.coeffs() / qn).toRotationMatrix();
  const Eigen::Matrix3d R_wd = R_wb * R_body_delta_;
  const Eigen::Vector3d p_wd = body_pos_w + R_wb * t_body_delta_;
  return solve_delta(R_wd.transpose() * (tip_w - p_wd), R_wd.transpose() * axis_w);
}

bool FiveAxisKinematics::forward(const double j[5], Eigen::Vector3d* tip, Eigen::Vector3d* axis) const {
  Eigen::Vector3d p;
  if (delta_.forward(j, &p) != DeltaStatus::kOk) return false;
  if (!std::isfinite(j[3]) || !std::isfinite(j[4])) return false;
  const double cp = std::cos(j[3]), sp = std::sin(j[3]), cy = std::cos(j[4]), sy = std::sin(j[4]);
  *tip = p + tip_offset(cp, sp, cy, sy);
  *axis = Eigen::Vector3d(cy * sp, sy, cy * cp);
  return true;
}

bool FiveAxisKinematics::within_limits(const double j[5]) const {
  const ToolGeometry& t = cfg_.tool;
  return delta_.within_limits(j) && j[3] >= t.pitch_min_rad && j[3] <= t.pitch_max_rad && j[4] >= t.yaw_min_rad &&
         j[4] <= t.yaw_max_rad;
}

}  // namespace hhr::ik
