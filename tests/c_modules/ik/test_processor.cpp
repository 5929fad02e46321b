#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "hhr/ik/processor.hpp"

using namespace hhr::ik;

namespace {

IkProcessor five_axis(ProcessConfig pc = {}) { return IkProcessor(make_five_axis(FiveAxisConfig{}), pc); }

StateIn state(int64_t utime) {
  StateIn s;
  s.utime = utime;
  return s;  // body at the world origin, identity: world = body = delta frame (default mount)
}

TargetIn target(double x, double y, double z) {
  TargetIn t;
  t.utime = 1;
  t.pos[0] = x; t.pos[1] = y; t.pos[2] = z;
  t.axis[0] = 0; t.axis[1] = 0; t.axis[2] = 1;
  t.tool_on = true;
  return t;
}

}  // namespace

TEST(Processor, HoldsTheRestPoseUntilATargetArrives) {
  IkProcessor dut = five_axis();
  const CmdOut o = dut.on_state(state(10));
  EXPECT_EQ(o.status, kCmdHoldNoTarget);
  EXPECT_EQ(o.n, 5);
  EXPECT_FALSE(o.tool_on);
  EXPECT_TRUE(dut.robot().within_limits(o.angle));
  EXPECT_EQ(o.utime, 10);
}

TEST(Processor, SolvesEveryStateForTheLatestTarget) {
  IkProcessor dut = five_axis();
  ASSERT_TRUE(dut.on_target(target(0.01, 0.0, 0.255)));
  const CmdOut a = dut.on_state(state(10));
  EXPECT_EQ(a.status, kCmdOk);
  EXPECT_TRUE(a.reachable);
  EXPECT_TRUE(a.tool_on);
  // the body moves 5 mm along y: the angles change to keep the tip in place
  StateIn s = state(11);
  s.pos[1] = 0.005;
  const CmdOut b = dut.on_state(s);
  EXPECT_EQ(b.status, kCmdOk);
  EXPECT_NE(a.angle[0], b.angle[0]);
  // far outside: clamped but commanded
  ASSERT_TRUE(dut.on_target(target(0.3, 0.0, 0.255)));
  const CmdOut c = dut.on_state(state(12));
  EXPECT_EQ(c.status, kCmdOk);
  EXPECT_FALSE(c.reachable);
  EXPECT_NEAR(c.clamp_dist_m, 0.23, 1e-9);
  EXPECT_EQ(dut.counters().clamped, 1);
}

TEST(Processor, MalformedTargetIsCountedAndHoldsTheLastCommand) {
  IkProcessor dut = five_axis();
  ASSERT_TRUE(dut.on_target(target(0.01, 0.0, 0.255)));
  const CmdOut good = dut.on_state(state(10));
  TargetIn bad = target(0.02, 0, 0.25);
  bad.axis[0] = bad.axis[1] = bad.axis[2] = 0;
  EXPECT_FALSE(dut.on_target(bad));
  TargetIn nan = target(NAN, 0, 0.25);
  EXPECT_FALSE(dut.on_target(nan));
  const CmdOut held = dut.on_state(state(11));
  EXPECT_EQ(held.status, kCmdHoldInvalid);
  EXPECT_FALSE(held.tool_on);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(held.angle[i], good.angle[i]);
  EXPECT_EQ(dut.counters().target_rejected, 2);
  // a valid target resumes
  ASSERT_TRUE(dut.on_target(target(0.0, 0.0, 0.255)));
  EXPECT_EQ(dut.on_state(state(12)).status, kCmdOk);
}

// Each rejection names the limit it hit; 10 km is the documented bound on
// positions (hhr::ik::kMaxCoordM), for states and targets alike.
TEST(Processor, RejectionsNameTheLimitThatWasHit) {
  EXPECT_EQ(target_problem(target(0.0, 0.0, 0.25)), nullptr);
  EXPECT_STREQ(target_problem(target(NAN, 0, 0.25)), "position not finite");
  const char* far = target_problem(target(0.0, 1.5e4, 0.25));
  ASSERT_NE(far, nullptr);
  EXPECT_NE(std::string(far).find("10 km"), std::string::npos) << far;
  EXPECT_EQ(target_problem(target(0.0, 0.99 * kMaxCoordM, 0.25)), nullptr);
  TargetIn zero = target(0, 0, 0.25);
  zero.axis[0] = zero.axis[1] = zero.axis[2] = 0;
  EXPECT_STREQ(target_problem(zero), "axis of zero length");
  StateIn s = state(1);
  EXPECT_EQ(state_problem(s), nullptr);
  s.pos[2] = -2e4;
  ASSERT_NE(state_problem(s), nullptr);
  EXPECT_NE(std::string(state_problem(s)).find("10 km"), std::string::npos);
  s = state(1);
  s.quat[0] = 3.0;
  EXPECT_STREQ(state_problem(s), "quaternion norm squared outside (0.25, 4)");
  // and the processor rejects what the check names
  IkProcessor dut = five_axis();
  EXPECT_FALSE(dut.on_target(target(0.0, 1.5e4, 0.25)));
  EXPECT_EQ(dut.counters().target_rejected, 1);
}

TEST(Processor, StaleOrInvalidStatesHold) {
  IkProcessor dut = five_axis();
  ASSERT_TRUE(dut.on_target(target(0.01, 0.0, 0.255)));
  const CmdOut good = dut.on_state(state(10));
  StateIn s = state(11);
  s.status = kStateInitialising;
  EXPECT_EQ(dut.on_state(s).status, kCmdHoldStale);
  s = state(12);
  s.pos_std[2] = 0.5;  // ESKF lost the robot
  EXPECT_EQ(dut.on_state(s).status, kCmdHoldStale);
  s = state(13);
  s.quat[0] = NAN;
  EXPECT_EQ(dut.on_state(s).status, kCmdHoldStale);
  s = state(14);
  s.quat[0] = 0;  // zero quaternion
  const CmdOut h = dut.on_state(s);
  EXPECT_EQ(h.status, kCmdHoldStale);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(h.angle[i], good.angle[i]);
  EXPECT_EQ(dut.on_state(state(9)).status, kCmdHoldStale);  // older than the last one
  EXPECT_EQ(dut.counters().state_out_of_order, 1);
  s = state(15);
  s.status = kStateMocapStale;  // IMU-only prediction is still used by default
  EXPECT_EQ(dut.on_state(s).status, kCmdOk);
  ProcessConfig strict;
  strict.hold_on_mocap_stale = true;
  IkProcessor dut2 = five_axis(strict);
  ASSERT_TRUE(dut2.on_target(target(0.01, 0.0, 0.255)));
  s.utime = 20;
  EXPECT_EQ(dut2.on_state(s).status, kCmdHoldStale);
}

TEST(Processor, TargetTimeoutInBusTime) {
  ProcessConfig pc;
  pc.target_timeout_s = 0.5;
  IkProcessor dut = five_axis(pc);
  TargetIn t = target(0.01, 0.0, 0.255);
  t.utime = 1000000;
  ASSERT_TRUE(dut.on_target(t));
  EXPECT_EQ(dut.on_state(state(1400000)).status, kCmdOk);
  EXPECT_EQ(dut.on_state(state(1600000)).status, kCmdHoldNoTarget);
}

TEST(Processor, NeverEmitsNanOrOutOfLimitWhateverItReceives) {
  // given a stream of random, often absurd, messages
  IkProcessor dut = five_axis();
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  const double specials[] = {NAN, INFINITY, -INFINITY, 1e300, -1e300, 0.0};
  auto val = [&](double scale) { return (rng() % 10 == 0) ? specials[rng() % 6] : scale * u(rng); };
  for (int i = 0; i < 20000; ++i) {
    TargetIn t;
    for (int k = 0; k < 3; ++k) { t.pos[k] = val(0.4); t.axis[k] = val(1.0); }
    if (rng() % 3 == 0) dut.on_target(t);
    StateIn s;
    s.utime = (rng() % 50 == 0) ? 0 : i * 1000;
    for (int k = 0; k < 3; ++k) { s.pos[k] = val(0.1); s.pos_std[k] = std::fabs(val(0.01)); }
    for (int k = 0; k < 4; ++k) s.quat[k] = val(1.0);
    s.status = static_cast<int8_t>(rng() % 5);
    const CmdOut o = dut.on_state(s);
    // then every command is finite and within the joint limits
    ASSERT_EQ(o.n, 5);
    ASSERT_TRUE(dut.robot().within_limits(o.angle));
    ASSERT_TRUE(std::isfinite(o.clamp_dist_m));
  }
  EXPECT_EQ(dut.counters().guard_tripped, 0);
  EXPECT_GT(dut.counters().target_rejected, 0);
  EXPECT_EQ(dut.counters().cmd_out, 20000);
}

TEST(Processor, SingleAxisCommandsTheGantryInMetres) {
  SingleAxisConfig c;
  c.stroke_m = 0.2;
  IkProcessor dut(make_single_axis(c), ProcessConfig{});
  TargetIn t = target(0.0, 0.0, 0.15);
  t.axis[0] = 1; t.axis[2] = 0;
  ASSERT_TRUE(dut.on_target(t));
  const CmdOut o = dut.on_state(state(5));
  EXPECT_EQ(o.n, 1);
  EXPECT_EQ(o.status, kCmdOk);
  EXPECT_EQ(o.angle[0], 0.1);  // clamped to the top of the stroke
  EXPECT_FALSE(o.reachable);
  EXPECT_NEAR(o.clamp_dist_m, 0.05, 1e-15);
}

namespace {

ProcessConfig watched(double timeout_s = 0.05) {
  ProcessConfig pc;
  pc.pose_timeout_s = timeout_s;
  return pc;
}

}  // namespace

TEST(Processor, PoseWatchRetractsTheToolWhenStatesStopByTheDrivesClock) {
  IkProcessor dut = five_axis(watched());
  CmdOut o;
  // before any state the watch is quiet: nothing to retract from, and the rig may still be starting
  EXPECT_FALSE(dut.on_clock(1'000'000, &o));
  ASSERT_TRUE(dut.on_target(target(0.01, 0.0, 0.255)));   // pen down, 95 mm ahead of the delta base
  const CmdOut drawing = dut.on_state(state(2'000'000));
  ASSERT_EQ(drawing.status, kCmdOk);
  // the drives' clock runs on, timed from its first message after the last state (its stamps are
  // another clock than the state's, so it does not matter that they are far apart): within the timeout
  // nothing extra is sent
  EXPECT_FALSE(dut.on_clock(9'010'000, &o));
  EXPECT_FALSE(dut.on_clock(9'050'000, &o));
  EXPECT_FALSE(dut.on_clock(9'060'000, &o));
  // past it: a retract command, tool off, at the clock's time
  ASSERT_TRUE(dut.on_clock(9'070'000, &o));
  EXPECT_EQ(o.status, kCmdHoldStale);
  EXPECT_FALSE(o.tool_on);
  EXPECT_EQ(o.utime, 9'070'000);
  EXPECT_TRUE(dut.robot().within_limits(o.angle));
  // the retract posture: the platform at workspace.retract_m (0.06 m), 100 mm nearer the base than the
  // workspace centre and 30 mm behind the nearest point of the sphere any target is drawn at
  DeltaKinematics dk(FiveAxisConfig{}.delta);
  Eigen::Vector3d platform;
  ASSERT_EQ(dk.forward(o.angle, &platform), DeltaStatus::kOk);
  EXPECT_NEAR(platform.z(), 0.06, 1e-9);
  EXPECT_NEAR(platform.x(), 0.0, 1e-9);
  EXPECT_NE(o.angle[0], drawing.angle[0]);
  EXPECT_EQ(o.angle[3], 0.0);
  EXPECT_EQ(o.angle[4], 0.0);
  // every clock message while the loss lasts gets the same command; one loss is counted once
  CmdOut again;
  ASSERT_TRUE(dut.on_clock(9'080'000, &again));
  for (int i = 0; i < 5; ++i) EXPECT_EQ(again.angle[i], o.angle[i]);
  EXPECT_EQ(dut.counters().pose_lost, 1);
  EXPECT_EQ(dut.counters().retract_out, 2);
  // the pose comes back: no solve for the old target (it answered a state from before the loss; a
  // late copy of it is ignored too), the tool stays retracted
  const CmdOut back = dut.on_state(state(2'200'000));
  EXPECT_EQ(back.status, kCmdHoldNoTarget);
  EXPECT_FALSE(back.tool_on);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(back.angle[i], o.angle[i]);
  TargetIn late = target(0.01, 0.0, 0.255);
  late.utime = 2'000'000;
  EXPECT_TRUE(dut.on_target(late));
  EXPECT_EQ(dut.counters().target_before_loss, 1);
  EXPECT_EQ(dut.on_state(state(2'210'000)).status, kCmdHoldNoTarget);
  EXPECT_FALSE(dut.on_clock(9'215'000, &o));   // states flow again: the watch is quiet
  // a target made after the pose came back resumes the drawing
  TargetIn fresh = target(0.01, 0.0, 0.255);
  fresh.utime = 2'210'000;
  ASSERT_TRUE(dut.on_target(fresh));
  const CmdOut resumed = dut.on_state(state(2'220'000));
  EXPECT_EQ(resumed.status, kCmdOk);
  EXPECT_TRUE(resumed.tool_on);
  EXPECT_NEAR(resumed.angle[0], drawing.angle[0], 1e-12);
}

TEST(Processor, PoseWatchOffByDefaultAndTheSingleAxisHoldsWithTheToolOff) {
  IkProcessor off = five_axis();
  CmdOut o;
  ASSERT_TRUE(off.on_target(target(0.01, 0.0, 0.255)));
  off.on_state(state(1'000'000));
  EXPECT_FALSE(off.on_clock(9'000'000, &o));   // pose_timeout_s = 0: no watch
  EXPECT_EQ(off.counters().clock_in, 1);
  IkProcessor gantry(make_single_axis(SingleAxisConfig{}), watched());
  TargetIn t;
  t.utime = 1;
  t.pos[2] = 0.05;
  t.tool_on = true;
  ASSERT_TRUE(gantry.on_target(t));
  const CmdOut a = gantry.on_state(state(1'000'000));
  ASSERT_EQ(a.status, kCmdOk);
  EXPECT_FALSE(gantry.on_clock(1'000'000, &o));
  ASSERT_TRUE(gantry.on_clock(1'100'000, &o));
  EXPECT_EQ(o.status, kCmdHoldStale);
  EXPECT_FALSE(o.tool_on);
  EXPECT_EQ(o.angle[0], a.angle[0]);   // no retract posture: the carriage holds
}
