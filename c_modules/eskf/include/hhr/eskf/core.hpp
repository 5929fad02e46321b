// The ESKF's math, as plain functions over fixed-size Eigen types (no state,
// no allocation). Notation follows Solà, "Quaternion kinematics for the
// error-state Kalman filter" (2017), with the GLOBAL angular error
// (Solà §7): true orientation R_t = Exp(dtheta) * R, dtheta in world axes.
//
// Nominal state x = [p v q ab bg tau] (tau: mocap clock offset, see README).
// Error state dx (16) = [dp(0..2) dv(3..5) dtheta(6..8) dab(9..11) dbg(12..14) dtau(15)].
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace hhr::eskf {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;
constexpr int kN = 16;                 // error-state dimension
using MatN = Eigen::Matrix<double, kN, kN>;
using VecN = Eigen::Matrix<double, kN, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

// Error-state block offsets.
enum : int { kP = 0, kV = 3, kTh = 6, kAb = 9, kBg = 12, kTau = 15 };

inline Mat3 skew(const Vec3& w) {
  Mat3 m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

// Exp map R^3 -> unit quaternion, closed form (Solà eq. 101). Per IMU step the
// angle is below 0.05 rad, where the 4-term Taylor series is exact to 1e-15 and
// saves the sin/cos/sqrt.
inline Quat quat_exp(const Vec3& phi) {
  const double a2 = phi.squaredNorm();
  if (a2 < 1e-2) {
    const double c = 1.0 - a2 * (1.0 / 8 - a2 * (1.0 / 384 - a2 * (1.0 / 46080)));
    const double s = 0.5 - a2 * (1.0 / 48 - a2 * (1.0 / 3840 - a2 * (1.0 / 645120)));
    return Quat(c, s * phi.x(), s * phi.y(), s * phi.z());
  }
  const double a = std::sqrt(a2);
  const double s = std::sin(0.5 * a) / a;
  return Quat(std::cos(0.5 * a), s * phi.x(), s * phi.y(), s * phi.z());
}

// Log map unit quaternion -> R^3 (rotation vector), shortest rotation.
inline Vec3 quat_log(const Quat& q_in) {
  Quat q = q_in.w() < 0 ? Quat(-q_in.w(), -q_in.x(), -q_in.y(), -q_in.z()) : q_in;
  const Vec3 v = q.vec();
  const double n = v.norm();
  if (n < 1e-12) return 2.0 * v / q.w();
  return 2.0 * std::atan2(n, q.w()) * v / n;
}

struct Nominal {
  Vec3 p = Vec3::Zero();        // IMU origin, world, m
  Vec3 v = Vec3::Zero();        // IMU origin velocity, world, m/s
  Quat q = Quat::Identity();    // body(IMU) -> world
  Vec3 ab = Vec3::Zero();       // accelerometer bias, body, m/s^2
  Vec3 bg = Vec3::Zero();       // gyro bias, body, rad/s
  double tau = 0.0;             // mocap stamp minus true capture time, s
};

// Sums over the samples since the covariance was last propagated (the
// "anchor"). Because the global-error dynamics are nilpotent
// (dtheta' = -R dbg, dv' = -[f]x dtheta - R dab, dp' = dv) the exact
// transition over any interval is a function of these integrals alone, so the
// covariance is propagated once per mocap update, not per IMU sample.
struct TransitionSums {
  double T = 0;                  // elapsed time, s
  Mat3 S_R = Mat3::Zero();       // int R ds
  Mat3 S_RR = Mat3::Zero();      // int int R
  Vec3 S_f = Vec3::Zero();       // int f ds, f = R (a_m - ab) world specific force
  Vec3 S_ff = Vec3::Zero();      // int int f
  Mat3 C_vg = Mat3::Zero();      // int [f]x S_R(s) ds
  Mat3 C_pg = Mat3::Zero();      // int C_vg
  void reset() { *this = TransitionSums{}; }
};

// Trapezoidal ("mid-point") integration of the nominal state from the IMU
// sample (a0, w0) to (a1, w1) over dt, and accumulation of the transition sums.
// The orientation is integrated exactly for the mean rate over the step.
// R: rotation matrix of x.q, in (start) and out (end): cached between steps.
inline void integrate(Nominal& x, Mat3& R, const Vec3& a0, const Vec3& w0, const Vec3& a1, const Vec3& w1,
                      double dt, const Vec3& gravity, TransitionSums& sums) {
  const Mat3 R0 = R;
  const Vec3 w_mid = 0.5 * (w0 + w1) - x.bg;
  x.q = (x.q * quat_exp(w_mid * dt)).normalized();
  R = x.q.toRotationMatrix();
  const Vec3 f = 0.5 * (R0 * (a0 - x.ab) + R * (a1 - x.ab));
  const Vec3 acc = f + gravity;
  x.p += (x.v + 0.5 * dt * acc) * dt;
  x.v += acc * dt;

  const Vec3 fdt = f * dt;
  for (int j = 0; j < 3; ++j) sums.C_vg.col(j) += fdt.cross(sums.S_R.col(j));   // [f dt]x S_R
  sums.C_pg += sums.C_vg * dt;
  sums.S_R += (0.5 * dt) * (R0 + R);
  sums.S_RR += sums.S_R * dt;
  sums.S_f += fdt;
  sums.S_ff += sums.S_f * dt;
  sums.T += dt;
}

inline void integrate(Nominal& x, const Vec3& a0, const Vec3& w0, const Vec3& a1, const Vec3& w1, double dt,
                      const Vec3& gravity, TransitionSums& sums) {
  Mat3 R = x.q.toRotationMatrix();
  integrate(x, R, a0, w0, a1, w1, dt, gravity, sums);
}

// Continuous noise densities (Solà §5.4.3), per sqrt(Hz) / random walks.
struct Noise {
  double accel = 2e-3;        // accelerometer white noise, m/s^2/sqrt(Hz)
  double gyro = 2e-4;         // gyro white noise, rad/s/sqrt(Hz)
  double accel_bias = 2e-4;   // accelerometer bias random walk, m/s^3/sqrt(Hz)
  double gyro_bias = 2e-5;    // gyro bias random walk, rad/s^2/sqrt(Hz)
  double clock = 1e-6;        // clock-offset random walk, s/sqrt(s): 1 us/sqrt(s), a synchronised pair of clocks
};

// P <- F P F^T + Q over the interval summarised by `s`. Q is split half before,
// half after the transition, a cheap second-order account of noise entering
// during the interval. `clock_state` false keeps the offset's variance at 0.
void propagate_covariance(MatN& P, const TransitionSums& s, const Noise& n, bool clock_state);

// A pose measurement of the marker constellation, its noise, and the geometry.
struct PoseMeas {
  Vec3 p;                      // marker-frame origin, world
  Quat q;                      // marker frame -> world
};
struct MarkerGeometry {
  Vec3 r_b = Vec3::Zero();           // marker-frame origin in the body (IMU) frame, m
  Quat q_bm = Quat::Identity();      // marker frame -> body frame
};

struct FuseResult {
  double mahalanobis2 = 0;     // nu^T S^-1 nu
  bool accepted = false;       // false: gated or S not positive definite (P untouched)
  VecN dx = VecN::Zero();      // the error-state estimate to inject (zero when not accepted)
};

// One position+orientation update linearised at x: innovation and Jacobian at x,
// P takes the (symmetric) Kalman update, the returned dx is for the caller to
// inject (into x itself, or, for the thesis's nearest-state method, into the
// current state). omega_b: bias-corrected body rate at x's time (clock-offset
// column); gate2: chi-square threshold (<= 0 disables gating).
FuseResult fuse_pose(const Nominal& x, MatN& P, const PoseMeas& z, const MarkerGeometry& g,
                     const Vec3& omega_b, double sigma_p, double sigma_r, double gate2,
                     bool clock_state);

// Innovation of z against the state x (position then rotation vector, world).
Vec6 pose_innovation(const Nominal& x, const PoseMeas& z, const MarkerGeometry& g);

// Error-state measurement Jacobian H (6 x 16) at x, written out densely (tests, docs).
Eigen::Matrix<double, 6, kN> pose_jacobian(const Nominal& x, const MarkerGeometry& g, const Vec3& omega_b);

// x (+) dx: inject an error state into the nominal state (global angle error).
inline void inject(Nominal& x, const VecN& dx) {
  x.p += dx.segment<3>(kP);
  x.v += dx.segment<3>(kV);
  x.q = (quat_exp(dx.segment<3>(kTh)) * x.q).normalized();
  x.ab += dx.segment<3>(kAb);
  x.bg += dx.segment<3>(kBg);
  x.tau += dx(kTau);
}

// The (dense) transition matrix equivalent to the sums, for tests.
MatN transition_matrix(const TransitionSums& s);

}  // namespace hhr::eskf
