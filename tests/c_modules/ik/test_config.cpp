#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>

#include "hhr/ik/config.hpp"

using namespace hhr::ik;

namespace {
const std::string kDir = std::string(HHR_SOURCE_DIR) + "/config/robots/";

std::string write_tmp(const std::string& text) {
  const std::string p = testing::TempDir() + "ik_cfg_" + std::to_string(std::hash<std::string>{}(text)) + ".toml";
  std::ofstream(p) << text;
  return p;
}

std::string error_of(const std::string& path, std::vector<std::string> ov = {}) {
  try {
    load_five_axis(path, ov);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Config, TheCommittedConfigsLoadWithTheThesisGeometry) {
  const FiveAxisFile f = load_five_axis(kDir + "five_axis.toml");
  EXPECT_DOUBLE_EQ(f.kin.delta.base_side_m, 0.121244);
  EXPECT_DOUBLE_EQ(f.kin.delta.forearm_m, 0.135);
  EXPECT_NEAR(f.kin.delta.alpha_min_rad, -4 * M_PI / 180, 1e-15);
  EXPECT_NEAR(f.kin.tool.pitch_max_rad, 35 * M_PI / 180, 1e-15);
  EXPECT_DOUBLE_EQ(f.kin.sphere.radius_m, 0.07);
  EXPECT_DOUBLE_EQ(f.motor.reduction, 89.0 / 24.0);
  // the delta works forwards: z_D = +x_B
  EXPECT_NEAR((f.kin.T_body_delta.linear() * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitX()).norm(), 0, 1e-15);
  EXPECT_NEAR((f.kin.T_body_delta.linear() * Eigen::Vector3d::UnitX() + Eigen::Vector3d::UnitZ()).norm(), 0, 1e-15);
  const SingleAxisFile s = load_single_axis(kDir + "single_axis.toml");
  EXPECT_DOUBLE_EQ(s.kin.stroke_m, 0.2);
  EXPECT_EQ(robot_kind(kDir + "single_axis.toml"), "single_axis");
}

TEST(Config, OverridesApply) {
  const FiveAxisFile f = load_five_axis(kDir + "five_axis.toml", {"workspace.radius_m=0.05", "process.cmd_channel=CMD2"});
  EXPECT_DOUBLE_EQ(f.kin.sphere.radius_m, 0.05);
  EXPECT_EQ(f.process.cmd_channel, "CMD2");
}

TEST(Config, ErrorsNameTheFileAndTheKey) {
  const std::string base = kDir + "five_axis.toml";
  EXPECT_NE(error_of(base, {"delta.forearm_mm=0.1"}).find("delta.forearm_mm: unknown key"), std::string::npos);
  EXPECT_NE(error_of(base, {"delta.forearm_m=-1"}).find("delta.forearm_m: must be > 0"), std::string::npos);
  EXPECT_NE(error_of(base, {"tool.yaw_max_deg=\"a lot\""}).find("tool.yaw_max_deg: expected a number"),
            std::string::npos);
  EXPECT_NE(error_of(base, {"workspace.centre_m=[0, 0, 1.0]"}).find("workspace.centre_m"), std::string::npos);
  EXPECT_NE(error_of(base, {"workspace.retract_m=[0, 0, 0.5]"}).find("workspace.retract_m: the retract position must be"),
            std::string::npos);
  EXPECT_NE(error_of(base, {"process.pose_timeout_s=-1"}).find("process.pose_timeout_s: must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(base, {"robot=\"single_axis\""}).find("expected \"five_axis\""), std::string::npos);
  EXPECT_NE(error_of(write_tmp("robot = \"five_axis\"\n[delta\n")).find(".toml:2:"), std::string::npos);  // file:line:col
  EXPECT_NE(error_of(base, {"paint.colour=1"}).find("paint.colour: unknown key (known: delta, motor, mount, process,"),
            std::string::npos);
  EXPECT_NE(error_of(write_tmp("[delta]\nforearm_m = 0.1\n")).find("robot: missing (expected \"five_axis\")"),
            std::string::npos);
  EXPECT_NE(error_of("/nonexistent/x.toml").find("/nonexistent/x.toml: no such config file"), std::string::npos);
}
