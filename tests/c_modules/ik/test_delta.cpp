#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hhr/ik/delta.hpp"

using hhr::ik::DeltaGeometry;
using hhr::ik::DeltaKinematics;
using hhr::ik::DeltaStatus;

namespace {

constexpr double kDeg = M_PI / 180.0;

// Independent check of one arm by bisection on the loop-closure residual
// (no closed form): elbow E(alpha) in the arm plane, joint J = P + R_e u.
double arm_residual(const DeltaGeometry& g, const Eigen::Vector3d& p, int arm, double alpha) {
  const double phi = arm * 2.0 * M_PI / 3.0;
  const Eigen::Vector3d u(std::cos(phi), std::sin(phi), 0.0);
  const double rb = g.base_side_m / (2.0 * std::sqrt(3.0)), re = g.effector_side_m / std::sqrt(3.0);
  const Eigen::Vector3d e = (rb + g.upper_arm_m * std::cos(alpha)) * u + Eigen::Vector3d(0, 0, g.upper_arm_m * std::sin(alpha));
  return (p + re * u - e).norm() - g.forearm_m;
}

}  // namespace

TEST(Delta, HandCheckedPoseOnTheAxisHasEqualAnglesMatchingBisection) {
  // given the thesis geometry and a platform 0.16 m straight ahead
  const DeltaGeometry g;
  const DeltaKinematics dut(g);
  const Eigen::Vector3d p(0, 0, 0.16);
  double a[3];
  // when
  ASSERT_EQ(dut.inverse(p, a), DeltaStatus::kOk);
  // then all three are equal, and equal the root of the loop closure found by bisection
  double lo = -20 * kDeg, hi = 80 * kDeg;  // residual > 0 at lo (arm back), < 0 at hi
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (arm_residual(g, p, 0, mid) > 0 ? lo : hi) = mid;
  }
  EXPECT_NEAR(a[0], lo, 1e-12);
  EXPECT_EQ(a[0], a[0]);
  EXPECT_NEAR(a[1], a[0], 1e-14);
  EXPECT_NEAR(a[2], a[0], 1e-14);
  // by hand: sin(alpha - 0.52 deg) = 0.5892 -> alpha ~ 36.6 deg
  EXPECT_NEAR(a[0] / kDeg, 36.6, 0.1);
}

TEST(Delta, InverseSatisfiesEveryLoopClosure) {
  const DeltaGeometry g;
  const DeltaKinematics dut(g);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-0.07, 0.07);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() > 0.07) continue;  // the workspace sphere
    const Eigen::Vector3d p = Eigen::Vector3d(0, 0, 0.16) + d;
    double a[3];
    ASSERT_EQ(dut.inverse(p, a), DeltaStatus::kOk) << p.transpose();
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(arm_residual(g, p, k, a[k]), 0.0, 1e-14);
  }
}

TEST(Delta, RoundTripOverTheWholeJointLimitedRegionIncludingEqualAnglePlanes) {
  // given a 2 mm grid over a box larger than the reach
  const DeltaKinematics dut{DeltaGeometry{}};
  int solved = 0;
  double max_err = 0;
  for (int ix = -140; ix <= 140; ix += 2)
    for (int iy = -140; iy <= 140; iy += 2)
      for (int iz = 0; iz <= 280; iz += 4) {
        const Eigen::Vector3d p(ix * 1e-3, iy * 1e-3, iz * 1e-3);  // y = 0 and x = 0 planes are on the grid
        double a[3];
        if (dut.inverse(p, a) != DeltaStatus::kOk) continue;
        ++solved;
        Eigen::Vector3d q;
        ASSERT_EQ(dut.forward(a, &q), DeltaStatus::kOk);
        max_err = std::max(max_err, (q - p).norm());
      }
  EXPECT_GT(solved, 100000);
  EXPECT_LT(max_err, 1e-9);
}

TEST(Delta, ForwardIsExactWhereTwoOrThreeAnglesCoincide) {
  const DeltaKinematics dut{DeltaGeometry{}};
  for (double a0 = 0.0; a0 < 1.2; a0 += 0.01) {
    for (double a1 : {a0, a0 + 0.1, a0 - 0.05}) {
      const double a[3] = {a1, a0, a0};  // alpha2 == alpha3: platform on the y = 0 plane
      Eigen::Vector3d p;
      ASSERT_EQ(dut.forward(a, &p), DeltaStatus::kOk);
      EXPECT_NEAR(p.y(), 0.0, 1e-15);
      double b[3];
      dut.inverse(p, b);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(b[k], a[k], 1e-12);
    }
  }
}

TEST(Delta, JointLimitParallelogramUnreachableAndInvalidAreReported) {
  const DeltaKinematics dut{DeltaGeometry{}};
  double a[3];
  // far away: no solution at all
  EXPECT_EQ(dut.inverse(Eigen::Vector3d(0, 0, 0.5), a), DeltaStatus::kUnreachable);
  // close to the base, off to the side of arm 0: arm 0 would have to swing behind -4 deg
  const DeltaStatus near_base = dut.inverse(Eigen::Vector3d(0.06, 0, 0.05), a);
  EXPECT_EQ(near_base, DeltaStatus::kJointLimit);
  EXPECT_LT(a[0], -4 * kDeg);
  // far along arm 0's hinge axis: forearm nearly parallel to its hinge
  EXPECT_EQ(dut.inverse(Eigen::Vector3d(0, 0.125, 0.16), a), DeltaStatus::kParallelogramLimit);
  EXPECT_EQ(dut.inverse(Eigen::Vector3d(NAN, 0, 0.16), a), DeltaStatus::kInvalidInput);
  const double bad[3] = {0, NAN, 0};
  Eigen::Vector3d p;
  EXPECT_EQ(dut.forward(bad, &p), DeltaStatus::kInvalidInput);
  DeltaGeometry short_forearms;
  short_forearms.forearm_m = 0.05;  // elbows (134.5 mm out at alpha = 0) too far apart for them
  const double zero[3] = {0, 0, 0};
  EXPECT_EQ(DeltaKinematics(short_forearms).forward(zero, &p), DeltaStatus::kUnreachable);
}

TEST(Delta, ConditioningFallsToZeroAtTheStretchedSingularity) {
  DeltaGeometry g;
  g.alpha_max_rad = M_PI;  // let the arms go where the singularity is
  g.parallelogram_min_rad = 0;
  const DeltaKinematics dut(g);
  double a[3], c_mid, c_edge;
  ASSERT_EQ(dut.inverse(Eigen::Vector3d(0, 0, 0.16), a, &c_mid), DeltaStatus::kOk);
  // find the farthest reachable point on the axis: the arms are stretched there
  double lo = 0.16, hi = 0.4;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (dut.inverse(Eigen::Vector3d(0, 0, mid), a) == DeltaStatus::kUnreachable ? hi : lo) = mid;
  }
  const DeltaStatus st = dut.inverse(Eigen::Vector3d(0, 0, lo), a, &c_edge);
  EXPECT_GT(c_mid, 0.2);
  EXPECT_LT(c_edge, 1e-4);
  EXPECT_EQ(st, DeltaStatus::kSingular);
}
