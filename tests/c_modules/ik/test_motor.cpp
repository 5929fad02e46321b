#include <gtest/gtest.h>

#include <cmath>

#include "hhr/ik/motor.hpp"

using hhr::ik::MotorConfig;
using hhr::ik::MotorConversion;

TEST(Motor, OneArmTurnIsTheBeltRatioTimesTheEncoder) {
  const MotorConversion dut{MotorConfig{}};
  // 8192 counts x 89/24 = 30378.67 counts per arm revolution
  EXPECT_NEAR(dut.counts(0, 2 * M_PI), 8192.0 * 89.0 / 24.0, 1e-9);
  EXPECT_NEAR(dut.counts(1, M_PI / 2), 7594.6667, 1e-3);
  EXPECT_EQ(dut.counts_rounded(2, M_PI / 2), 7595);
  EXPECT_NEAR(dut.resolution_rad(), 2.0684e-4, 1e-7);
}

TEST(Motor, ZeroOffsetAndDirectionRoundTrip) {
  MotorConfig c;
  c.zero_counts[1] = 1234.5;
  c.direction[1] = -1;
  const MotorConversion dut(c);
  EXPECT_EQ(dut.counts(1, 0.0), 1234.5);
  EXPECT_LT(dut.counts(1, 0.1), 1234.5);
  for (double a = -0.1; a < 1.6; a += 0.01) EXPECT_NEAR(dut.alpha(1, dut.counts(1, a)), a, 1e-14);
  // whole counts round trip to within half a count
  EXPECT_NEAR(dut.alpha(0, static_cast<double>(dut.counts_rounded(0, 0.3))), 0.3, 0.5 * dut.resolution_rad());
}
