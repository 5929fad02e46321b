#include <gtest/gtest.h>

#include <cmath>

#include "hhr/ik/single_axis.hpp"

using hhr::ik::SingleAxisConfig;
using hhr::ik::SingleAxisKinematics;

namespace {
SingleAxisConfig tilted() {
  SingleAxisConfig c;
  c.stroke_m = 0.2;
  c.T_body_nozzle.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  c.T_body_nozzle.translation() = Eigen::Vector3d(0.1, -0.02, 0.05);
  return c;
}
}  // namespace

TEST(SingleAxis, TargetOnTheNozzleLineIsReachedExactly) {
  const SingleAxisConfig cfg = tilted();
  const SingleAxisKinematics dut(cfg);
  const Eigen::Vector3d pb(1, 2, 0.5);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(1.0, Eigen::Vector3d(0, 0, 1)));
  const Eigen::Isometry3d T_wn = Eigen::Translation3d(pb) * q * cfg.T_body_nozzle;
  // a target 60 mm up the gantry, nozzle pointing along +x_N
  const auto s = dut.solve_world(pb, q, T_wn * Eigen::Vector3d(0, 0, 0.06), T_wn.linear() * Eigen::Vector3d(1, 0, 0));
  ASSERT_TRUE(s.valid);
  EXPECT_NEAR(s.pos_m, 0.06, 1e-12);
  EXPECT_TRUE(s.reachable);
  EXPECT_NEAR(s.clamp_dist_m, 0.0, 1e-12);
  EXPECT_NEAR(s.axis_err_rad, 0.0, 1e-6);
}

TEST(SingleAxis, BeyondTheStrokeAndOutOfPlaneAreReported) {
  const SingleAxisKinematics dut(tilted());
  // 30 mm past the top end, 4 mm to the left, 3 mm ahead
  const auto s = dut.solve_nozzle(Eigen::Vector3d(0.003, 0.004, 0.13), Eigen::Vector3d(0, 1, 0));
  ASSERT_TRUE(s.valid);
  EXPECT_EQ(s.pos_m, 0.1);
  EXPECT_NEAR(s.along_clamp_m, 0.03, 1e-15);
  EXPECT_NEAR(s.out_of_plane_m.x(), 0.003, 1e-15);
  EXPECT_NEAR(s.out_of_plane_m.y(), 0.004, 1e-15);
  EXPECT_NEAR(s.clamp_dist_m, std::sqrt(0.03 * 0.03 + 0.005 * 0.005), 1e-15);
  EXPECT_FALSE(s.reachable);
  EXPECT_NEAR(s.axis_err_rad, M_PI / 2, 1e-12);
  // within the tolerance of the line: reachable
  EXPECT_TRUE(dut.solve_nozzle(Eigen::Vector3d(0.001, 0.001, -0.05), Eigen::Vector3d(1, 0, 0)).reachable);
  EXPECT_FALSE(dut.solve_nozzle(Eigen::Vector3d(NAN, 0, 0), Eigen::Vector3d(1, 0, 0)).valid);
}
