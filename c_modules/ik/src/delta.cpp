// Rotary delta kinematics. Derivation (per arm, in the arm's own frame:
// radial u_i, hinge axis t_i = z x u_i, z):
//   q = P + (R_eff - R_base) u_i, components (a, b, c) along (u_i, t_i, z);
//   elbow E = L_A (cos alpha, 0, sin alpha);  |q - E| = L_B
//   => a cos(alpha) + c sin(alpha) = K,  K = (a^2 + b^2 + c^2 + L_A^2 - L_B^2) / (2 L_A)
//   with rho^2 = a^2 + c^2, S = sqrt(rho^2 - K^2) the elbow-out root is
//   (cos alpha, sin alpha) = (a K + c S, c K - a S) / rho^2
// so one sqrt and one atan2 per arm. S is also the forearm's component along
// the elbow's direction of motion, so S / L_B measures the distance to the
// type-1 (arm-stretched/folded) singularity for free.
//
// Forward: each platform joint lies on a sphere of radius L_B about
// C_i = E_i - R_eff u_i. The three spheres are intersected through the
// circumcentre of C_1 C_2 C_3 and the triangle normal, which stays well
// conditioned when two or three alphas are equal (no division by differences
// of elbow heights, unlike the textbook elimination).
#include "hhr/ik/delta.hpp"

#include <cmath>

#include <Eigen/Geometry>
#include <Eigen/LU>

namespace hhr::ik {

const char* to_string(DeltaStatus s) {
  switch (s) {
    case DeltaStatus::kOk: return "ok";
    case DeltaStatus::kUnreachable: return "unreachable";
    case DeltaStatus::kJointLimit: return "joint limit";
    case DeltaStatus::kParallelogramLimit: return "parallelogram limit";
    case DeltaStatus::kSingular: return "singular";
    case DeltaStatus::kInvalidInput: return "invalid input";
  }
  return "?";
}

DeltaKinematics::DeltaKinematics(const DeltaGeometry& g) : g_(g) {
  const double sqrt3 = std::sqrt(3.0);
  rb_ = g.base_side_m / (2.0 * sqrt3);
  re_ = g.effector_side_m / sqrt3;
  d_ = rb_ - re_;
  la2_m_lb2_ = g.upper_arm_m * g.upper_arm_m - g.forearm_m * g.forearm_m;
  inv_2la_ = 1.0 / (2.0 * g.upper_arm_m);
  b_max_ = g.forearm_m * std::cos(g.parallelogram_min_rad);
  for (int i = 0; i < 3; ++i) {
    const double phi = i * 2.0 * M_PI / 3.0;
    cphi_[i] = std::cos(phi);
    sphi_[i] = std::sin(phi);
  }
  // Exact values so that the symmetry planes are exactly symmetric in floating point.
  cphi_[0] = 1.0; sphi_[0] = 0.0;
  cphi_[1] = -0.5; sphi_[1] = sqrt3 / 2.0;
  cphi_[2] = -0.5; sphi_[2] = -sqrt3 / 2.0;
}

DeltaStatus DeltaKinematics::inverse(const Eigen::Vector3d& p, double alpha[3]) const {
  return inverse(p, alpha, nullptr);
}

DeltaStatus DeltaKinematics::inverse(const Eigen::Vector3d& p, double alpha[3], double* conditioning) const {
  if (conditioning) *conditioning = 0.0;
  if (!(std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z()))) return DeltaStatus::kInvalidInput;
  DeltaStatus st = DeltaStatus::kOk;
  const double c = p.z();
  const double pp = p.squaredNorm();
  Eigen::Matrix3d f;
  double s_min = 1e300;
  for (int i = 0; i < 3; ++i) {
    const double a0 = cphi_[i] * p.x() + sphi_[i] * p.y();
    const double b = -sphi_[i] * p.x() + cphi_[i] * p.y();
    const double a = a0 - d_;
    // a^2 + b^2 + c^2 = |p|^2 - 2 d a0 + d^2
    const double k = (pp - 2.0 * d_ * a0 + d_ * d_ + la2_m_lb2_) * inv_2la_;
    const double rho2 = a * a + c * c;
    const double disc = rho2 - k * k;
    if (!(disc >= 0.0)) return DeltaStatus::kUnreachable;
    const double s = std::sqrt(disc);
    const double yc = a * k + c * s, ys = c * k - a * s;  // rho^2 (cos alpha, sin alpha)
    alpha[i] = std::atan2(ys, yc);
    if (st == DeltaStatus::kOk) {
      if (std::fabs(b) > b_max_) st = DeltaStatus::kParallelogramLimit;
      else if (alpha[i] < g_.alpha_min_rad || alpha[i] > g_.alpha_max_rad) st = DeltaStatus::kJointLimit;
    }
    if (conditioning) {
      // forearm in the arm frame: (a - L_A cos, b, c - L_A sin) / L_B
      const double inv = g_.upper_arm_m / rho2;
      const double fa = a - yc * inv, fc = c - ys * inv;
      f.col(i) << (cphi_[i] * fa - sphi_[i] * b), (sphi_[i] * fa + cphi_[i] * b), fc;
      s_min = std::fmin(s_min, s);
    }
  }
  if (conditioning) {
    const double inv_lb = 1.0 / g_.forearm_m;
    *conditioning = std::fmin(std::fabs(f.determinant()) * inv_lb * inv_lb * inv_lb, s_min * inv_lb);
    if (st == DeltaStatus::kOk && *conditioning < g_.min_conditioning) st = DeltaStatus::kSingular;
  }
  return st;
}

DeltaStatus DeltaKinematics::forward(const double alpha[3], Eigen::Vector3d* p) const {
  Eigen::Vector3d c[3], w[3];
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(alpha[i])) return DeltaStatus::kInvalidInput;
    const double ca = std::cos(alpha[i]), sa = std::sin(alpha[i]);
    const double r = d_ + g_.upper_arm_m * ca;
    c[i] = Eigen::Vector3d(r * cphi_[i], r * sphi_[i], g_.upper_arm_m * sa);
    w[i] = Eigen::Vector3d(-sa * cphi_[i], -sa * sphi_[i], ca);
  }
  const Eigen::Vector3d d1 = c[1] - c[0], d2 = c[2] - c[0];
  const Eigen::Vector3d n = d1.cross(d2);
  const double n2 = n.squaredNorm();
  if (!(n2 > 0.0)) return DeltaStatus::kUnreachable;
  const Eigen::Vector3d cc_rel = (d1.squaredNorm() * d2.cross(n) + d2.squaredNorm() * n.cross(d1)) / (2.0 * n2);
  const double h2 = g_.forearm_m * g_.forearm_m - cc_rel.squaredNorm();
  if (!(h2 >= 0.0)) return DeltaStatus::kUnreachable;
  const Eigen::Vector3d off = std::sqrt(h2 / n2) * n;
  const Eigen::Vector3d cc = c[0] + cc_rel;
  // Two assembly modes, mirror images through the elbows' plane: take the one
  // with every forearm ahead of its elbow along the elbow's motion (S_i >= 0),
  // which is the one inverse() computes.
  const Eigen::Vector3d pa = cc + off, pb = cc - off;
  double ma = 1e300;
  for (int i = 0; i < 3; ++i) ma = std::fmin(ma, (pa - c[i]).dot(w[i]));
  if (ma >= 0.0) {  // the usual case: no need to look at the mirror image
    *p = pa;
    return DeltaStatus::kOk;
  }
  double mb = 1e300;
  for (int i = 0; i < 3; ++i) mb = std::fmin(mb, (pb - c[i]).dot(w[i]));
  *p = ma >= mb ? pa : pb;
  return DeltaStatus::kOk;
}

bool DeltaKinematics::within_limits(const double alpha[3]) const {
  for (int i = 0; i < 3; ++i)
    if (!(alpha[i] >= g_.alpha_min_rad && alpha[i] <= g_.alpha_max_rad)) return false;
  return true;
}

}  // namespace hhr::ik
