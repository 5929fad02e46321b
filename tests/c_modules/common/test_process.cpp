// The mains' shared command line and RIG_STATUS reporter (process.hpp).
#include <gtest/gtest.h>

#include <vector>

#include "hhr/process.hpp"

namespace {

struct Argv {
  std::vector<std::string> s;
  std::vector<char*> p;
  explicit Argv(std::vector<std::string> a) : s(std::move(a)) {
    for (auto& x : s) p.push_back(x.data());
  }
  int argc() const { return static_cast<int>(p.size()); }
  char** argv() { return p.data(); }
};

}  // namespace

TEST(Process, CommonArgsAndAProgramsOwn) {
  Argv a({"prog", "--config", "f.toml", "--set", "a.b=1", "--set", "c=x", "--lcm-url", "memq://", "--robot", "r"});
  hhr::CommonArgs args;
  std::string robot;
  const int rc = hhr::parse_common_args(
      "prog", "usage\n", a.argc(), a.argv(), args,
      [&](const std::string& arg, const std::function<std::string()>& value, std::string&) {
        if (arg != "--robot") return false;
        robot = value();
        return true;
      });
  EXPECT_EQ(rc, hhr::kContinue);
  EXPECT_EQ(args.config_path, "f.toml");
  EXPECT_EQ(args.overrides, (std::vector<std::string>{"a.b=1", "c=x"}));
  EXPECT_EQ(args.lcm_url, "memq://");
  EXPECT_EQ(robot, "r");
}

TEST(Process, BadUsageIsAConfigErrorAndHelpExitsZero) {
  hhr::CommonArgs args;
  Argv unknown({"prog", "--bogus"});
  EXPECT_EQ(hhr::parse_common_args("prog", "", unknown.argc(), unknown.argv(), args), hhr::kExitConfigError);
  Argv missing({"prog", "--config"});
  EXPECT_EQ(hhr::parse_common_args("prog", "", missing.argc(), missing.argv(), args), hhr::kExitConfigError);
  Argv bad({"prog", "--n", "0"});
  auto extra = [](const std::string& arg, const std::function<std::string()>& value, std::string& error) {
    if (arg != "--n") return false;
    if (value() == "0") error = "--n must be > 0";
    return true;
  };
  EXPECT_EQ(hhr::parse_common_args("prog", "", bad.argc(), bad.argv(), args, extra), hhr::kExitConfigError);
  Argv help({"prog", "--help"});
  testing::internal::CaptureStdout();
  EXPECT_EQ(hhr::parse_common_args("prog", "usage: prog\n", help.argc(), help.argv(), args), hhr::kExitOk);
  EXPECT_EQ(testing::internal::GetCapturedStdout(), "usage: prog\n");
}

// uptime_s is bus time since the process's first report, whichever call made it.
TEST(Process, UptimeIsBusTimeSinceTheFirstReport) {
  lcm::LCM lcm("memq://");
  ASSERT_TRUE(lcm.good());
  std::vector<double> uptimes;
  lcm.subscribeFunction(
      "RIG_STATUS",
      +[](const lcm::ReceiveBuffer*, const std::string&, const hhr::process_status_t* m, std::vector<double>* out) {
        out->push_back(m->uptime_s);
      },
      &uptimes);
  hhr::StatusReporter status(lcm, "test", 1000000);
  status.publish(5000000);                      // a direct report first
  EXPECT_TRUE(status.maybe_publish(5500000));   // the first periodic one
  EXPECT_FALSE(status.maybe_publish(6000000));  // not due
  EXPECT_TRUE(status.maybe_publish(7500000));
  while (lcm.handleTimeout(0) > 0) {
  }
  ASSERT_EQ(uptimes.size(), 3u);
  EXPECT_DOUBLE_EQ(uptimes[0], 0.0);
  EXPECT_DOUBLE_EQ(uptimes[1], 0.5);
  EXPECT_DOUBLE_EQ(uptimes[2], 2.5);
}
