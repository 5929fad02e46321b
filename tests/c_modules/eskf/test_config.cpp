// The process's TOML configuration: the committed file loads, errors name the key.
#include <gtest/gtest.h>

#include <fstream>

#include "hhr/eskf/config.hpp"

using namespace hhr::eskf;

TEST(Config, CommittedFileLoadsAndMatchesDefaults) {
  ProcessConfig c;
  ASSERT_EQ(load_config(std::string(HHR_REPO_DIR) + "/config/eskf.toml", {}, c), "");
  EXPECT_EQ(c.filter.delay, DelayMethod::Replay);
  EXPECT_EQ(c.imu_channel, "IMU");
  EXPECT_DOUBLE_EQ(c.filter.mocap_pos_std_m, Config{}.mocap_pos_std_m);
}

TEST(Config, OverridesApplyWithBareStringsAndTomlValues) {
  ProcessConfig c;
  ASSERT_EQ(load_config("", {"delay.method=nearest", "mocap.marker_pos_m=[0.1, 0, 0.2]", "init.poses=3",
                             "clock.estimate=false"},
                        c),
            "");
  EXPECT_EQ(c.filter.delay, DelayMethod::Nearest);
  EXPECT_DOUBLE_EQ(c.filter.marker.r_b.z(), 0.2);
  EXPECT_EQ(c.filter.init_poses, 3);
  EXPECT_FALSE(c.filter.estimate_clock_offset);
}

TEST(Config, ErrorsNameTheKey) {
  ProcessConfig c;
  EXPECT_NE(load_config("", {"mocap.bogus=1"}, c).find("mocap.bogus: unknown key (known in [mocap]: pos_std_m, "),
            std::string::npos);
  EXPECT_NE(load_config("", {"noise.accel=\"loud\""}, c).find("noise.accel: expected a number"), std::string::npos);
  EXPECT_NE(load_config("", {"noise.accel=-1"}, c).find("noise.accel must be > 0"), std::string::npos);
  EXPECT_NE(load_config("", {"delay.method=fastest"}, c).find("delay.method"), std::string::npos);
  EXPECT_NE(load_config("", {"delay.max_delay_s=1.0"}, c).find("IMU ring"), std::string::npos);
  const std::string path = ::testing::TempDir() + "/eskf_bad.toml";
  std::ofstream(path) << "[mocap]\npos_std_m = [1\n";
  EXPECT_NE(load_config(path, {}, c).find(path + ":2:"), std::string::npos);  // file:line:col
  EXPECT_NE(load_config("/nonexistent/eskf.toml", {}, c), "");
}
