// The common checked-TOML reader: keys, types, overrides and the error texts
// (file, key, position) that eskf and ik show their users.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "hhr/config.hpp"

namespace cfg = hhr::config;

namespace {

struct Demo {
  double speed_mps = 1.0, angle_rad = 0.0;
  int count = 3;
  bool on = false;
  std::string name = "demo";
  double offset_m[3] = {0, 0, 0};
  std::vector<cfg::Key> keys() {
    return {cfg::number("motion.speed_mps", speed_mps, "speed, m/s"),
            cfg::number("motion.angle_deg", angle_rad, "angle, deg", M_PI / 180.0),
            cfg::integer("motion.count", count, "how many"),
            cfg::boolean("flags.on", on, "switch"),
            cfg::string("name", name, "what it is called"),
            cfg::numbers("mount.offset_m", offset_m, 3, "offset, m")};
  }
};

std::string write(const std::string& name, const std::string& text) {
  const std::string p = ::testing::TempDir() + "/" + name;
  std::ofstream(p) << text;
  return p;
}

}  // namespace

TEST(Config, FileThenOverridesSetTheKeys) {
  Demo d;
  const std::string p = write("common_ok.toml",
                              "name = \"x\"\n[motion]\nspeed_mps = 2\nangle_deg = 90.0\ncount = 7\n"
                              "[flags]\non = true\n[mount]\noffset_m = [0.1, 0, -2]\n");
  std::set<std::string> given;
  ASSERT_EQ(cfg::load(p, {"motion.count=9", "name=bare_word", "mount={offset_m=[1, 2, 3]}"}, d.keys(), &given), "");
  EXPECT_DOUBLE_EQ(d.speed_mps, 2.0);  // an integer is a number
  EXPECT_NEAR(d.angle_rad, M_PI / 2, 1e-15);  // stored in the unit of the code, read in the unit of the name
  EXPECT_EQ(d.count, 9);  // the override wins
  EXPECT_TRUE(d.on);
  EXPECT_EQ(d.name, "bare_word");  // a bare word is a string
  EXPECT_DOUBLE_EQ(d.offset_m[2], 3.0);  // an inline table is flattened
  EXPECT_EQ(given.count("motion.speed_mps"), 1u);
  EXPECT_EQ(given.count("nothing"), 0u);
}

TEST(Config, NoFileMeansDefaults) {
  Demo d;
  ASSERT_EQ(cfg::load("", {}, d.keys()), "");
  EXPECT_EQ(d.count, 3);
}

TEST(Config, UnknownKeysNameTheFileTheKeyAndTheKnownKeys) {
  Demo d;
  const std::string p = write("common_unknown.toml", "[motion]\nspeed_mph = 3\n");
  EXPECT_EQ(cfg::load(p, {}, d.keys()),
            p + ": motion.speed_mph: unknown key (known in [motion]: speed_mps, angle_deg, count)");
  EXPECT_EQ(cfg::load("", {"colour=1"}, d.keys()), "--set: colour: unknown key (known: flags, motion, mount, name)");
  EXPECT_EQ(cfg::load("", {"motion"}, d.keys()), "--set motion: expected key=value");
}

TEST(Config, WrongTypesAndValuesNameTheKey) {
  Demo d;
  EXPECT_EQ(cfg::load("", {"motion.speed_mps=\"fast\""}, d.keys()), "--set: motion.speed_mps: expected a number");
  EXPECT_EQ(cfg::load("", {"motion.speed_mps=nan"}, d.keys()), "--set: motion.speed_mps: expected a finite number");
  EXPECT_EQ(cfg::load("", {"motion.count=1.5"}, d.keys()), "--set: motion.count: expected an integer");
  EXPECT_EQ(cfg::load("", {"flags.on=1"}, d.keys()), "--set: flags.on: expected true or false");
  EXPECT_EQ(cfg::load("", {"name=\"\""}, d.keys()), "--set: name: must not be empty");
  EXPECT_EQ(cfg::load("", {"mount.offset_m=[1, 2]"}, d.keys()), "--set: mount.offset_m: expected a list of 3 numbers");
  EXPECT_EQ(cfg::load("", {"mount.offset_m=[1, 2, inf]"}, d.keys()), "--set: mount.offset_m: expected finite numbers");
  EXPECT_EQ(d.offset_m[2], 0.0);  // a rejected list changes nothing
}

TEST(Config, SyntaxErrorsGiveFileLineAndColumn) {
  Demo d;
  const std::string p = write("common_syntax.toml", "[motion]\nspeed_mps = [1\n");
  const std::string e = cfg::load(p, {}, d.keys());
  EXPECT_EQ(e.rfind(p + ":2:16: ", 0), 0u) << e;  // where the open array meets the end of the file
  EXPECT_EQ(cfg::load("/nonexistent/x.toml", {}, d.keys()), "/nonexistent/x.toml: no such config file (or not readable)");
}

TEST(Config, PeekReadsOneStringAndIgnoresTheRest) {
  const std::string p = write("common_peek.toml", "robot = \"five_axis\"\n[other]\nx = 1\n");
  std::string kind;
  ASSERT_EQ(cfg::peek_string(p, "robot", kind), "");
  EXPECT_EQ(kind, "five_axis");
  EXPECT_EQ(cfg::peek_string(p, "other.x", kind), p + ": other.x: expected a non-empty string");
  EXPECT_EQ(cfg::peek_string(p, "colour", kind), p + ": colour: missing");
}

TEST(Config, DescribeShowsEveryKeyInItsFileUnit) {
  Demo d;
  d.angle_rad = M_PI / 4;
  const std::string s = cfg::describe(d.keys());
  EXPECT_NE(s.find("  motion.angle_deg = 45   # angle, deg\n"), std::string::npos) << s;
  EXPECT_NE(s.find("  mount.offset_m = [0, 0, 0]   # offset, m\n"), std::string::npos) << s;
  EXPECT_NE(s.find("  name = \"demo\"   # what it is called\n"), std::string::npos) << s;
}
