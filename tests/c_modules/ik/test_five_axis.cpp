#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hhr/ik/five_axis.hpp"

using hhr::ik::DeltaStatus;
using hhr::ik::FiveAxisConfig;
using hhr::ik::FiveAxisKinematics;
using hhr::ik::SolveStatus;

namespace {
constexpr double kDeg = M_PI / 180.0;

FiveAxisConfig mounted() {
  FiveAxisConfig c;
  c.T_body_delta.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  c.T_body_delta.translation() = Eigen::Vector3d(0.03, 0.0, -0.02);
  return c;
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Brute force over the servo box: the smallest angle from `want` to any reachable tool axis.
double nearest_reachable_angle(const FiveAxisConfig& cfg, const Eigen::Vector3d& want, double step_rad) {
  double best = 1e9;
  for (double pp = cfg.tool.pitch_min_rad; pp <= cfg.tool.pitch_max_rad + 1e-12; pp += step_rad)
    for (double yy = cfg.tool.yaw_min_rad; yy <= cfg.tool.yaw_max_rad + 1e-12; yy += step_rad)
      best = std::min(best, angle_between(want, Eigen::Vector3d(std::cos(yy) * std::sin(pp), std::sin(yy),
                                                                std::cos(yy) * std::cos(pp))));
  return best;
}
}  // namespace

TEST(FiveAxis, HandCheckedStraightToolSitsOnTheAxis) {
  // given the default chain with pitch = yaw = 0: all offsets add up along +z_D
  const FiveAxisKinematics dut{FiveAxisConfig{}};
  const double tool_len = 0.015 + 0.020 + 0.060;
  // when the tip is asked for straight ahead of the workspace centre
  const auto s = dut.solve_delta(Eigen::Vector3d(0, 0, 0.16 + tool_len), Eigen::Vector3d(0, 0, 2.0));
  // then the platform sits at the centre, tool straight, target met exactly
  ASSERT_EQ(s.status, SolveStatus::kOk);
  EXPECT_TRUE(s.reachable);
  EXPECT_EQ(s.clamp_dist_m, 0.0);
  EXPECT_NEAR(s.joints[3], 0.0, 1e-15);
  EXPECT_NEAR(s.joints[4], 0.0, 1e-15);
  double a[3];
  dut.delta().inverse(Eigen::Vector3d(0, 0, 0.16), a);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(s.joints[i], a[i], 1e-14);
}

TEST(FiveAxis, HandCheckedPitchThenYawDirections) {
  const FiveAxisKinematics dut{FiveAxisConfig{}};
  Eigen::Vector3d tip, axis;
  double a[3];
  dut.delta().inverse(Eigen::Vector3d(0, 0, 0.16), a);
  // +30 deg pitch tips the tool towards +x_D (the body's down)
  double j1[5] = {a[0], a[1], a[2], 30 * kDeg, 0};
  ASSERT_TRUE(dut.forward(j1, &tip, &axis));
  EXPECT_NEAR(axis.x(), 0.5, 1e-15);
  EXPECT_NEAR(axis.z(), std::sqrt(3) / 2, 1e-15);
  // pitch is about the pitch axis point 15 mm ahead of the platform
  EXPECT_NEAR(tip.x(), 0.080 * 0.5, 1e-15);
  EXPECT_NEAR(tip.z(), 0.16 + 0.015 + 0.080 * std::sqrt(3) / 2, 1e-15);
  // +45 deg yaw turns it towards +y_D (left), after the pitch
  double j2[5] = {a[0], a[1], a[2], 30 * kDeg, 45 * kDeg};
  ASSERT_TRUE(dut.forward(j2, &tip, &axis));
  EXPECT_NEAR(axis.y(), std::sin(45 * kDeg), 1e-15);
  EXPECT_NEAR(axis.x(), std::cos(45 * kDeg) * 0.5, 1e-15);
  // and the inverse recovers exactly those angles
  double p, y;
  FiveAxisKinematics::axis_to_pitch_yaw(axis, &p, &y);
  EXPECT_NEAR(p, 30 * kDeg, 1e-15);
  EXPECT_NEAR(y, 45 * kDeg, 1e-15);
}

TEST(FiveAxis, WorldRoundTripIsExactOverTheWorkspace) {
  // given random body poses and random reachable joint sets
  const FiveAxisConfig cfg = mounted();
  const FiveAxisKinematics dut(cfg);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::uniform_real_distribution<double> up(cfg.tool.pitch_min_rad, cfg.tool.pitch_max_rad), uy(-60 * kDeg, 60 * kDeg);
  double max_pos = 0, max_rot = 0;
  int n = 0;
  while (n < 20000) {
    Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() > 1) continue;
    // every 3rd sample on a plane where two alphas coincide (azimuth 0, +-60 deg)
    if (n % 3 == 0) {
      const double az = (n % 9 / 3 - 1) * M_PI / 3;
      const double r = d.head<2>().norm();
      d.head<2>() = Eigen::Vector2d(r * std::cos(az), r * std::sin(az));
    }
    double a[3];
    if (dut.delta().inverse(cfg.sphere.centre_m + 0.07 * d, a) != DeltaStatus::kOk) continue;
    const double j[5] = {a[0], a[1], a[2], up(rng), uy(rng)};
    Eigen::Vector3d tip_d, axis_d;
    ASSERT_TRUE(dut.forward(j, &tip_d, &axis_d));
    const Eigen::Vector3d pb(u(rng), u(rng), 1 + u(rng));
    const Eigen::Quaterniond q = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized();
    const Eigen::Isometry3d T_wd = Eigen::Translation3d(pb) * q * cfg.T_body_delta;
    // when solving in the world
    const auto s = dut.solve_world(pb, q, T_wd * tip_d, T_wd.linear() * axis_d);
    // then the forward kinematics land on the target
    ASSERT_EQ(s.status, SolveStatus::kOk);
    ASSERT_TRUE(s.reachable);
    Eigen::Vector3d tip2, axis2;
    ASSERT_TRUE(dut.forward(s.joints, &tip2, &axis2));
    max_pos = std::max(max_pos, (tip2 - tip_d).norm());
    max_rot = std::max(max_rot, angle_between(axis2, axis_d));
    for (int k = 0; k < 5; ++k) EXPECT_NEAR(s.joints[k], j[k], 1e-9);
    ++n;
  }
  EXPECT_LT(max_pos, 1e-9);
  EXPECT_LT(max_rot, 1e-9);
}

TEST(FiveAxis, PositionOutsideTheSphereIsScaledOntoItAndReported) {
  const FiveAxisKinematics dut{FiveAxisConfig{}};
  const double tool_len = 0.095;
  // 0.1 m to the side of the workspace centre: 30 mm outside the 70 mm sphere
  const auto s = dut.solve_delta(Eigen::Vector3d(0.0, 0.1, 0.16 + tool_len), Eigen::Vector3d(0, 0, 1));
  ASSERT_EQ(s.status, SolveStatus::kOk);
  EXPECT_FALSE(s.reachable);
  EXPECT_NEAR(s.clamp_dist_m, 0.03, 1e-12);
  EXPECT_EQ(s.clamp_rot_rad, 0.0);
  Eigen::Vector3d tip, axis;
  ASSERT_TRUE(dut.forward(s.joints, &tip, &axis));
  EXPECT_NEAR((tip - Eigen::Vector3d(0, 0.07, 0.16 + tool_len)).norm(), 0.0, 1e-12);
  EXPECT_TRUE(dut.within_limits(s.joints));
}

TEST(FiveAxis, WithoutTheSphereTheJointLimitsClampExactlyToTheirBoundary) {
  FiveAxisConfig cfg;
  cfg.sphere.radius_m = 0;  // joint limits only
  const FiveAxisKinematics dut(cfg);
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(0.3, 0.3, -1),
                                    Eigen::Vector3d(0, 0, 1)}) {
    const Eigen::Vector3d tip = Eigen::Vector3d(0, 0, 0.16 + 0.095) + 0.5 * dir.normalized();
    const auto s = dut.solve_delta(tip, Eigen::Vector3d(0, 0, 1));
    ASSERT_EQ(s.status, SolveStatus::kOk);
    EXPECT_FALSE(s.reachable);
    EXPECT_TRUE(dut.within_limits(s.joints));
    Eigen::Vector3d t2, a2;
    ASSERT_TRUE(dut.forward(s.joints, &t2, &a2));
    EXPECT_NEAR((t2 - tip).norm(), s.clamp_dist_m, 1e-12);
    // on the boundary: 1e-6 m further along the same line is refused
    const Eigen::Vector3d p = t2 - Eigen::Vector3d(0, 0, 0.095);
    double a[3], c;
    EXPECT_EQ(dut.delta().inverse(p, a, &c), DeltaStatus::kOk);
    EXPECT_NE(dut.delta().inverse(p + 1e-6 * dir.normalized(), a, &c), DeltaStatus::kOk);
  }
}

TEST(FiveAxis, OrientationBeyondTheServosGoesToTheClosestDirection) {
  const FiveAxisConfig cfg;
  const FiveAxisKinematics dut(cfg);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < 300; ++i) {
    Eigen::Vector3d want(n(rng), n(rng), n(rng));
    want.normalize();
    if (want.z() < 0.2) continue;  // keep to the front half-space
    double p = 0, y = 0;
    FiveAxisKinematics::axis_to_pitch_yaw(want, &p, &y);
    dut.clamp_pitch_yaw(&p, &y);
    const Eigen::Vector3d got(std::cos(y) * std::sin(p), std::sin(y), std::cos(y) * std::cos(p));
    const double best = nearest_reachable_angle(cfg, want, 0.25 * kDeg);
    EXPECT_LE(angle_between(want, got), best + 1e-9) << want.transpose();
    EXPECT_GE(angle_between(want, got), best - 0.2 * kDeg);
  }
  // and the solve reports it
  const auto s = dut.solve_delta(Eigen::Vector3d(0, 0, 0.25), Eigen::Vector3d(std::sin(-40 * kDeg), 0, std::cos(40 * kDeg)));
  ASSERT_EQ(s.status, SolveStatus::kOk);
  EXPECT_FALSE(s.reachable);
  EXPECT_NEAR(s.joints[3], -15 * kDeg, 1e-15);
  EXPECT_NEAR(s.clamp_rot_rad, 25 * kDeg, 1e-12);
}

// Pitch wraps: a target axis pointing backwards (pitch near +-180 deg) is
// nearer the +35 deg limit than the -15 deg one for pitches in (-180, -170).
// Comparing unwrapped angles clamped those to -15 (up to 4.1 deg off).
TEST(FiveAxis, OrientationClampComparesPitchAroundTheCircle) {
  const FiveAxisConfig cfg;
  const FiveAxisKinematics dut(cfg);
  double worst_excess = 0.0;
  for (double p0 = -180.0; p0 <= 180.0; p0 += 5.0) {
    for (double y0 = -80.0; y0 <= 80.0; y0 += 20.0) {
      const Eigen::Vector3d want(std::cos(y0 * kDeg) * std::sin(p0 * kDeg), std::sin(y0 * kDeg),
                                 std::cos(y0 * kDeg) * std::cos(p0 * kDeg));
      double p = 0, y = 0;
      FiveAxisKinematics::axis_to_pitch_yaw(want, &p, &y);
      dut.clamp_pitch_yaw(&p, &y);
      ASSERT_GE(p, cfg.tool.pitch_min_rad);
      ASSERT_LE(p, cfg.tool.pitch_max_rad);
      const Eigen::Vector3d got(std::cos(y) * std::sin(p), std::sin(y), std::cos(y) * std::cos(p));
      const double best = nearest_reachable_angle(cfg, want, 0.5 * kDeg);
      worst_excess = std::max(worst_excess, angle_between(want, got) - best);
      EXPECT_LE(angle_between(want, got), best + 1e-9) << "pitch " << p0 << " yaw " << y0 << " deg";
    }
  }
  EXPECT_LE(worst_excess, 1e-9);
  // the case from the defect report: -175 deg goes to the +35 deg limit
  double p = -175 * kDeg, y = 0.3;
  dut.clamp_pitch_yaw(&p, &y);
  EXPECT_NEAR(p, 35 * kDeg, 1e-15);
}

TEST(FiveAxis, MalformedTargetsAreRefused) {
  const FiveAxisKinematics dut{FiveAxisConfig{}};
  EXPECT_EQ(dut.solve_delta(Eigen::Vector3d(0, 0, 0.25), Eigen::Vector3d::Zero()).status, SolveStatus::kInvalidInput);
  EXPECT_EQ(dut.solve_delta(Eigen::Vector3d(0, NAN, 0.25), Eigen::Vector3d(0, 0, 1)).status, SolveStatus::kInvalidInput);
  EXPECT_EQ(dut.solve_delta(Eigen::Vector3d(0, 0, 0.25), Eigen::Vector3d(0, INFINITY, 1)).status,
            SolveStatus::kInvalidInput);
  EXPECT_EQ(dut.solve_world(Eigen::Vector3d::Zero(), Eigen::Quaterniond(0, 0, 0, 0), Eigen::Vector3d(0.2, 0, 0),
                            Eigen::Vector3d(1, 0, 0))
                .status,
            SolveStatus::kInvalidInput);
}

TEST(FiveAxis, AnyFiniteTargetGivesJointsWithinLimits) {
  // given garbage-but-finite targets all over the place
  const FiveAxisConfig cfg = mounted();
  const FiveAxisKinematics dut(cfg);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int i = 0; i < 20000; ++i) {
    const auto s = dut.solve_world(Eigen::Vector3d(u(rng), u(rng), u(rng)),
                                   Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized(),
                                   Eigen::Vector3d(u(rng), u(rng), u(rng)), Eigen::Vector3d(u(rng), u(rng), u(rng)));
    if (s.status != SolveStatus::kOk) continue;  // only a zero axis can do this here
    ASSERT_TRUE(dut.within_limits(s.joints));
    ASSERT_TRUE(std::isfinite(s.clamp_dist_m));
  }
}
