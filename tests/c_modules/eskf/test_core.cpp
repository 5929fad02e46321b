// The ESKF's math: Jacobians against finite differences, quaternion
// integration against the closed form, the block-sparse covariance
// propagation against the dense product.
#include <gtest/gtest.h>

#include <random>

#include "hhr/eskf/core.hpp"
#include "hhr/eskf/sim.hpp"

using namespace hhr::eskf;

namespace {

const Vec3 kG(0, 0, -9.81);

// Difference of two nominal states in error-state coordinates (global angle error).
VecN boxminus(const Nominal& a, const Nominal& b) {
  VecN d;
  d.segment<3>(kP) = a.p - b.p;
  d.segment<3>(kV) = a.v - b.v;
  d.segment<3>(kTh) = quat_log(a.q * b.q.conjugate());
  d.segment<3>(kAb) = a.ab - b.ab;
  d.segment<3>(kBg) = a.bg - b.bg;
  d(kTau) = a.tau - b.tau;
  return d;
}

struct ImuSeq {
  std::vector<Vec3> a, w;
  double dt = 1e-3;
};

// A strongly rotating, accelerating 20-sample IMU sequence.
ImuSeq make_seq(int n) {
  ImuSeq s;
  for (int i = 0; i <= n; ++i) {
    const double t = i * s.dt;
    s.a.emplace_back(3 * std::sin(40 * t) + 1, -2 + 5 * t, 9.81 + 4 * std::cos(30 * t));
    s.w.emplace_back(6 * std::sin(25 * t), 4 - 50 * t, 3 * std::cos(20 * t));
  }
  return s;
}

Nominal run(Nominal x, const ImuSeq& s, TransitionSums& sums) {
  for (std::size_t i = 1; i < s.a.size(); ++i) integrate(x, s.a[i - 1], s.w[i - 1], s.a[i], s.w[i], s.dt, kG, sums);
  return x;
}

Nominal some_state() {
  Nominal x;
  x.p = Vec3(0.3, -0.1, 1.0);
  x.v = Vec3(0.5, -0.8, 0.3);
  x.q = quat_exp(Vec3(0.4, -0.7, 1.1));
  x.ab = Vec3(0.05, -0.02, 0.03);
  x.bg = Vec3(0.004, -0.003, 0.002);
  x.tau = 0.001;
  return x;
}

}  // namespace

TEST(QuaternionIntegration, ConstantRateMatchesClosedForm) {
  // given a constant body rate, when integrated over 1000 steps, then q = q0 Exp(w T)
  const Vec3 w(2.0, -7.0, 4.0);
  Nominal x;
  x.q = quat_exp(Vec3(0.1, 0.2, 0.3));
  const Quat q0 = x.q;
  TransitionSums sums;
  for (int i = 0; i < 1000; ++i) integrate(x, kG * -1, w, kG * -1, w, 1e-3, kG, sums);
  const Quat expected = q0 * quat_exp(w * 1.0);
  EXPECT_LT(quat_log(x.q * expected.conjugate()).norm(), 1e-9);
}

TEST(QuaternionIntegration, LinearRateAboutFixedAxisMatchesClosedForm) {
  // given w(t) = axis * (1 + 9 t), then the angle is t + 4.5 t^2 (trapezoid is exact for linear rates)
  const Vec3 axis = Vec3(1, 2, -2).normalized();
  Nominal x;
  TransitionSums sums;
  const double dt = 1e-3;
  for (int i = 0; i < 700; ++i) {
    const double t0 = i * dt, t1 = t0 + dt;
    integrate(x, Vec3::Zero(), axis * (1 + 9 * t0), Vec3::Zero(), axis * (1 + 9 * t1), dt, kG, sums);
  }
  const double T = 0.7;
  const Quat expected = quat_exp(axis * (T + 4.5 * T * T));
  EXPECT_LT(quat_log(x.q * expected.conjugate()).norm(), 1e-9);
}

TEST(QuaternionIntegration, ExpLogRoundTrip) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int i = 0; i < 200; ++i) {
    const Vec3 phi(u(rng), u(rng), u(rng));
    EXPECT_LT((quat_log(quat_exp(phi)) - phi).norm(), 1e-12);
    EXPECT_NEAR(quat_exp(phi).norm(), 1.0, 1e-14);
  }
}

TEST(TransitionJacobian, MatchesFiniteDifferences) {
  // given a nominal trajectory over 20 ms of violent motion, when each error
  // component is perturbed at the start, then the end perturbation is F e_i.
  const ImuSeq seq = make_seq(20);
  const Nominal x0 = some_state();
  TransitionSums sums;
  const Nominal x1 = run(x0, seq, sums);
  const MatN F = transition_matrix(sums);
  for (int i = 0; i < kN; ++i) {
    const double eps = i < kTh ? 1e-5 : 1e-6;
    VecN e = VecN::Zero();
    e(i) = eps;
    Nominal xp = x0;
    inject(xp, e);
    TransitionSums unused;
    const VecN numeric = boxminus(run(xp, seq, unused), x1) / eps;
    const VecN analytic = F.col(i);
    EXPECT_LT((numeric - analytic).norm(), 2e-3 * std::max(1.0, analytic.norm()) + 1e-6)
        << "column " << i << "\nnumeric  " << numeric.transpose() << "\nanalytic " << analytic.transpose();
  }
}

TEST(TransitionJacobian, BlockSparsePropagationEqualsDense) {
  const ImuSeq seq = make_seq(12);
  TransitionSums sums;
  run(some_state(), seq, sums);
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 1);
  MatN A;
  for (int r = 0; r < kN; ++r)
    for (int c = 0; c < kN; ++c) A(r, c) = n(rng);
  const MatN P0 = A * A.transpose() * 1e-4 + MatN::Identity() * 1e-6;
  Noise noise;
  MatN P = P0;
  propagate_covariance(P, sums, noise, true);
  MatN Qh = MatN::Zero();
  Qh.diagonal().segment<3>(kV).setConstant(noise.accel * noise.accel * sums.T / 2);
  Qh.diagonal().segment<3>(kTh).setConstant(noise.gyro * noise.gyro * sums.T / 2);
  Qh.diagonal().segment<3>(kAb).setConstant(noise.accel_bias * noise.accel_bias * sums.T / 2);
  Qh.diagonal().segment<3>(kBg).setConstant(noise.gyro_bias * noise.gyro_bias * sums.T / 2);
  Qh(kTau, kTau) = noise.clock * noise.clock * sums.T / 2;
  const MatN F = transition_matrix(sums);
  const MatN expected = F * (P0 + Qh) * F.transpose() + Qh;
  EXPECT_LT((P - expected).norm(), 1e-12 * expected.norm());
}

TEST(MeasurementJacobian, MatchesFiniteDifferences) {
  // given a marker offset from the IMU and a measurement equal to the prediction
  // (H is the Jacobian at zero innovation), then d(innovation)/d(dx) = -H
  Nominal x = some_state();
  MarkerGeometry g;
  g.r_b = Vec3(0.05, -0.03, 0.12);
  g.q_bm = quat_exp(Vec3(0.2, 0.1, -0.3));
  const Vec3 omega(1.0, -3.0, 2.0);
  PoseMeas z{x.p + x.q * g.r_b, x.q * g.q_bm};
  const auto H = pose_jacobian(x, g, omega);
  const Vec6 nu0 = pose_innovation(x, z, g);
  for (int i = 0; i < kTau; ++i) {
    VecN e = VecN::Zero();
    e(i) = 1e-7;
    Nominal xp = x;
    inject(xp, e);
    const Vec6 numeric = -(pose_innovation(xp, z, g) - nu0) / 1e-7;
    EXPECT_LT((numeric - H.col(i)).norm(), 1e-5) << "column " << i;
  }
}

TEST(MeasurementJacobian, ClockColumnIsMinusPoseRate) {
  // given the true trajectory, h(x(t - d)) - h(x(t)) = H_tau d for a small offset d
  const sim::Trajectory traj(2, 5.0, 15.0, 8.0);
  MarkerGeometry g;
  g.r_b = Vec3(0.05, -0.03, 0.12);
  const double t = 2.345, d = 1e-6;
  auto state = [&](double tt) {
    const sim::Truth tr = traj.eval(tt);
    Nominal x;
    x.p = tr.p, x.v = tr.v, x.q = tr.q;
    return std::make_pair(x, tr.w_b);
  };
  const auto [x, w] = state(t);
  const auto [xe, we] = state(t - d);
  (void)we;
  const PoseMeas z_early{xe.p + xe.q * g.r_b, xe.q * g.q_bm};
  const Vec6 numeric = pose_innovation(x, z_early, g) / d;  // = h(x(t-d)) - h(x(t)), per second
  const auto H = pose_jacobian(x, g, w);
  EXPECT_LT((numeric - H.col(kTau)).norm(), 1e-3 * H.col(kTau).norm());
}

TEST(PoseUpdate, GateRejectsOutlierWithoutTouchingCovariance) {
  Nominal x = some_state();
  MatN P = MatN::Identity() * 1e-6;
  const MatN P0 = P;
  MarkerGeometry g;
  PoseMeas z{x.p + Vec3(0.05, 0, 0), x.q};  // 5 cm off: a marker swap
  const FuseResult r = fuse_pose(x, P, z, g, Vec3::Zero(), 2e-4, 1e-3, 27.86, true);
  EXPECT_FALSE(r.accepted);
  EXPECT_GT(r.mahalanobis2, 1000);
  EXPECT_EQ(P, P0);
}

TEST(PoseUpdate, UpdateShrinksCovarianceAndStaysSymmetric) {
  Nominal x = some_state();
  MatN P = MatN::Identity() * 1e-4;
  MarkerGeometry g;
  g.r_b = Vec3(0.1, 0, 0);
  PoseMeas z{x.p + x.q * g.r_b + Vec3(1e-4, 0, 0), x.q};
  const FuseResult r = fuse_pose(x, P, z, g, Vec3(1, 2, 3), 2e-4, 1e-3, 27.86, true);
  ASSERT_TRUE(r.accepted);
  EXPECT_LT(P(0, 0), 1e-4);
  EXPECT_LT((P - P.transpose()).norm(), 1e-18);
  EXPECT_GT(r.dx(0), 0);
}
