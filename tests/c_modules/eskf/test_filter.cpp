// hhr::eskf::Filter on synthetic hand-held data: each delay method, the clock
// offset, gating, dropouts, divergence reset, bad input, and no allocation.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include <Eigen/Eigenvalues>

#include "hhr/eskf/filter.hpp"
#include "hhr/eskf/sim.hpp"

using namespace hhr::eskf;

// Counts heap allocations in this test binary (for the no-allocation test).
static std::atomic<long> g_allocs{0};
void* operator new(std::size_t n) {
  ++g_allocs;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace {

struct Result {
  double mean_mm = 0, max_mm = 0;
  Nominal final;
  MatN P_final;
  Counters c;
};

const sim::Trajectory& traj() {
  static const sim::Trajectory t(11, 12.0, 20.0, 10.0);
  return t;
}

sim::Recording rec(sim::Scenario s, uint32_t seed = 21) {
  return sim::record(traj(), sim::ImuModel{}, sim::MocapModel::for_scenario(s), seed);
}

Result run(const Config& cfg, const sim::Recording& r, bool zero_latency = false) {
  auto dut = std::make_unique<Filter>(cfg);
  Result out;
  double sum = 0;
  int n = 0;
  sim::play(*dut, r, zero_latency, [&](std::size_t i) {
    if (i < 2000) return;  // 2 s to converge
    const double e = sim::pos_error(dut->state(), r.imu[i].truth) * 1e3;
    sum += e, ++n;
    out.max_mm = std::max(out.max_mm, e);
  });
  out.mean_mm = sum / n;
  out.final = dut->state();
  out.P_final = dut->head_covariance();
  out.c = dut->counters();
  return out;
}

Config with(DelayMethod m) {
  Config c;
  c.delay = m;
  return c;
}

}  // namespace

TEST(DelayMethods, ReplayTracksWithinAFewTenthsOfAMillimetre) {
  const Result r = run(with(DelayMethod::Replay), rec(sim::Scenario::Aligned));
  EXPECT_LT(r.mean_mm, 0.3);
  EXPECT_LT(r.max_mm, 1.0);
  EXPECT_EQ(r.c.mocap_gated, 0);
  EXPECT_EQ(r.c.resets, 0);
  EXPECT_GT(r.c.replays, 1000);
}

TEST(DelayMethods, NearestIsCloseWhenCaptureTimesSitOnImuTicks) {
  const Result r = run(with(DelayMethod::Nearest), rec(sim::Scenario::Aligned));
  EXPECT_LT(r.mean_mm, 0.4);
  EXPECT_EQ(r.c.resets, 0);
}

TEST(DelayMethods, NoCorrectionIsFarWorseThanEitherCorrection) {
  Config c = with(DelayMethod::None);
  c.gate_chi2 = 0;  // ungated: the thesis's "no correction" baseline
  const Result none = run(c, rec(sim::Scenario::Aligned));
  const Result nearest = run(with(DelayMethod::Nearest), rec(sim::Scenario::Aligned));
  EXPECT_GT(none.mean_mm, 5.0);
  EXPECT_GT(none.mean_mm, 20 * nearest.mean_mm);
}

TEST(DelayMethods, ReplayIsExactWhateverTheArrivalOrder) {
  // given the same poses arriving with a constant 13 ms and with 13-24 ms
  // jittered latency (some out of order), when all have been fused, then the
  // replayed filter ends in the same state: re-fusion is exact.
  const sim::Recording aligned = rec(sim::Scenario::Aligned);
  sim::Recording jitter = aligned;
  std::mt19937 rng(4);
  std::uniform_int_distribution<int64_t> lat(13000, 24000);
  for (auto& e : jitter.mocap) e.m.recv_us = e.true_capture_us + lat(rng);
  std::stable_sort(jitter.mocap.begin(), jitter.mocap.end(),
                   [](const auto& a, const auto& b) { return a.m.recv_us < b.m.recv_us; });
  const Result a = run(with(DelayMethod::Replay), aligned);
  const Result j = run(with(DelayMethod::Replay), jitter);
  EXPECT_GT(j.c.mocap_out_of_order, 0);
  EXPECT_EQ(j.c.mocap_fused, a.c.mocap_fused);
  EXPECT_LT((a.final.p - j.final.p).norm(), 1e-9);
  EXPECT_LT(quat_log(a.final.q * j.final.q.conjugate()).norm(), 1e-9);
  EXPECT_LT((a.final.ab - j.final.ab).norm(), 1e-9);
  EXPECT_LT((a.P_final - j.P_final).norm(), 1e-9 * a.P_final.norm());
}

TEST(DelayMethods, ReplayInterpolatesCaptureTimesBetweenImuTicks) {
  // given capture times 0.5 ms off the IMU ticks, replay stays as good as aligned; nearest does not
  const Result rp = run(with(DelayMethod::Replay), rec(sim::Scenario::Phase));
  const Result ra = run(with(DelayMethod::Replay), rec(sim::Scenario::Aligned));
  const Result np = run(with(DelayMethod::Nearest), rec(sim::Scenario::Phase));
  EXPECT_LT(rp.mean_mm, 1.1 * ra.mean_mm);
  EXPECT_GT(np.mean_mm, 2 * rp.mean_mm);
}

TEST(ClockOffset, EstimateConvergesToTheStampBias) {
  // given mocap stamps 2 ms late against the IMU clock, the offset state finds it
  const Result r = run(with(DelayMethod::Replay), rec(sim::Scenario::Clock));
  EXPECT_NEAR(r.final.tau, 0.002, 0.0002);
  EXPECT_LT(r.mean_mm, 0.3);
}

TEST(ClockOffset, NotEstimatedWhenDisabled) {
  Config c = with(DelayMethod::Replay);
  c.estimate_clock_offset = false;
  const Result r = run(c, rec(sim::Scenario::Clock));
  EXPECT_EQ(r.final.tau, 0.0);
}

TEST(Covariance, SymmetricAndPositiveDefiniteOverALongRun) {
  const sim::Recording r = rec(sim::Scenario::Jitter);
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  int checked = 0;
  sim::play(*dut, r, false, [&](std::size_t i) {
    if (i % 97 != 0 || !dut->initialised()) return;
    const MatN P = dut->head_covariance();
    ASSERT_LT((P - P.transpose()).norm(), 1e-12 * P.norm()) << "sample " << i;
    Eigen::SelfAdjointEigenSolver<MatN> es(P);
    ASSERT_GT(es.eigenvalues().minCoeff(), 0.0) << "sample " << i;
    ++checked;
  });
  EXPECT_GT(checked, 100);
}

TEST(Gating, MarkerSwapIsRejectedNotFused) {
  // given two poses 10 cm / 0.5 rad off (a marker swap), they are gated and the estimate is undisturbed
  sim::Recording r = rec(sim::Scenario::Aligned);
  int swapped = 0;
  for (auto& e : r.mocap)
    if (e.true_capture_us == 5000000 || e.true_capture_us == 5010000) {
      e.m.pos += Vec3(0.1, 0, 0);
      e.m.quat = quat_exp(Vec3(0, 0, 0.5)) * e.m.quat;
      ++swapped;
    }
  ASSERT_EQ(swapped, 2);
  const Result res = run(with(DelayMethod::Replay), r);
  EXPECT_EQ(res.c.mocap_gated, 2);
  EXPECT_LT(res.max_mm, 1.0);
  EXPECT_EQ(res.c.resets, 0);
}

TEST(Dropout, PredictsOnlyThenRecovers) {
  // given no tracking between 5.0 and 5.5 s: status goes stale, the std grows, then both recover
  sim::Recording r = rec(sim::Scenario::Aligned);
  for (auto& e : r.mocap)
    if (e.true_capture_us >= 5000000 && e.true_capture_us < 5500000) e.m.tracked = false;
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  double std_before = 0, std_during = 0, err_after = 0;
  Status st_during = Status::Ok, st_after = Status::MocapStale;
  sim::play(*dut, r, false, [&](std::size_t i) {
    if (i == 4990) std_before = dut->output().pos_std.norm();
    if (i == 5500) {
      std_during = dut->output().pos_std.norm();
      st_during = dut->output().status;
    }
    if (i == 6500) {
      st_after = dut->output().status;
      err_after = sim::pos_error(dut->state(), r.imu[i].truth);
    }
  });
  EXPECT_EQ(st_during, Status::MocapStale);
  EXPECT_GT(std_during, 5 * std_before);
  EXPECT_EQ(st_after, Status::Ok);
  EXPECT_LT(err_after, 1e-3);
  EXPECT_EQ(dut->counters().mocap_untracked, 50);
  EXPECT_EQ(dut->counters().resets, 0);
}

TEST(Reset, PersistentJumpIsDetectedAsDivergenceAndReinitialises) {
  // given the mocap world jumping 0.3 m at 5 s for good (a re-calibration), the
  // filter gates, declares divergence, reports RESET once, re-initialises and tracks the new frame
  sim::Recording r = rec(sim::Scenario::Aligned);
  const Vec3 jump(0.3, 0, 0);
  for (auto& e : r.mocap)
    if (e.true_capture_us >= 5000000) e.m.pos += jump;
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  int reset_samples = 0;
  double err_end = 1;
  sim::play(*dut, r, false, [&](std::size_t i) {
    if (dut->output().status == Status::Reset) ++reset_samples;
    if (i == r.imu.size() - 1) {
      sim::Truth t = r.imu[i].truth;
      t.p += jump;
      err_end = sim::pos_error(dut->state(), t);
    }
  });
  EXPECT_EQ(dut->counters().resets, 1);
  EXPECT_EQ(reset_samples, 1);
  EXPECT_EQ(dut->counters().inits, 2);
  EXPECT_LT(err_end, 1e-3);
}

TEST(Initialisation, FromTheFirstTwoPoses) {
  const sim::Recording r = rec(sim::Scenario::Aligned);
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  for (std::size_t i = 0; i < 40; ++i) dut->add_imu(r.imu[i].s);
  EXPECT_EQ(dut->output().status, Status::Initialising);
  ASSERT_EQ(dut->add_mocap(r.mocap[0].m), MocapResult::Initialising);
  ASSERT_EQ(dut->add_mocap(r.mocap[1].m), MocapResult::Initialised);
  EXPECT_TRUE(dut->initialised());
  EXPECT_LT(sim::pos_error(dut->state(), r.imu[39].truth), 0.005);
  EXPECT_LT(sim::rot_error(dut->state(), r.imu[39].truth), 0.02);
}

TEST(BadInput, ImuSamplesRejectedAndCounted) {
  auto dut = std::make_unique<Filter>(Config{});
  ImuSample s;
  s.t_us = 1000;
  s.accel = Vec3(0, 0, 9.81);
  EXPECT_EQ(dut->add_imu(s), ImuResult::Accepted);
  s.t_us = 2000, s.seq = 1;
  s.accel.x() = std::nan("");
  EXPECT_EQ(dut->add_imu(s), ImuResult::Bad);
  s.accel.x() = 0;
  s.gyro.y() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(dut->add_imu(s), ImuResult::Bad);
  s.gyro.y() = 100;  // rad/s: beyond full scale
  EXPECT_EQ(dut->add_imu(s), ImuResult::OutOfRange);
  s.gyro.y() = 0;
  s.t_us = 500;
  EXPECT_EQ(dut->add_imu(s), ImuResult::OutOfOrder);
  s.t_us = 2000, s.seq = 5;  // samples 1..4 lost
  EXPECT_EQ(dut->add_imu(s), ImuResult::Accepted);
  s.t_us = 200000, s.seq = 6;  // 198 ms gap
  EXPECT_EQ(dut->add_imu(s), ImuResult::GapReset);
  const Counters& c = dut->counters();
  EXPECT_EQ(c.imu_bad, 2);
  EXPECT_EQ(c.imu_out_of_range, 1);
  EXPECT_EQ(c.imu_out_of_order, 1);
  EXPECT_EQ(c.imu_dropped, 4);
  EXPECT_EQ(c.imu_gaps, 1);
}

TEST(BadInput, MocapDuplicatesTooOldAndNonsenseCounted) {
  const sim::Recording r = rec(sim::Scenario::Aligned);
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  std::size_t j = 0;
  for (std::size_t i = 0; i < 3000; ++i) {
    while (j < r.mocap.size() && r.mocap[j].m.recv_us < r.imu[i].s.t_us) dut->add_mocap(r.mocap[j++].m);
    dut->add_imu(r.imu[i].s);
  }
  ASSERT_TRUE(dut->initialised());
  MocapSample dup = r.mocap[j - 1].m;
  EXPECT_EQ(dut->add_mocap(dup), MocapResult::Duplicate);
  MocapSample old = dup;
  old.stamp_us -= 150000;  // 150 ms ago
  EXPECT_EQ(dut->add_mocap(old), MocapResult::TooOld);
  MocapSample nan = dup;
  nan.stamp_us += 1;
  nan.pos.x() = std::nan("");
  EXPECT_EQ(dut->add_mocap(nan), MocapResult::Bad);
  MocapSample bad_q = dup;
  bad_q.quat = Quat(2, 0, 0, 0);
  EXPECT_EQ(dut->add_mocap(bad_q), MocapResult::Bad);
  const Counters& c = dut->counters();
  EXPECT_EQ(c.mocap_duplicate, 1);
  EXPECT_EQ(c.mocap_too_old, 1);
  EXPECT_EQ(c.mocap_bad, 2);
}

TEST(Realtime, NoHeapAllocationPerSample) {
  const sim::Recording r = rec(sim::Scenario::Jitter);
  const auto plan = sim::schedule(r, false);
  auto dut = std::make_unique<Filter>(with(DelayMethod::Replay));
  std::size_t k = 0;
  for (; k < plan.size() && !(dut->initialised() && plan[k].imu_index > 3000); ++k)
    plan[k].is_imu ? (void)dut->add_imu(r.imu[plan[k].imu_index].s) : (void)dut->add_mocap(plan[k].m);
  const long before = g_allocs.load();
  for (; k < plan.size(); ++k) {
    plan[k].is_imu ? (void)dut->add_imu(r.imu[plan[k].imu_index].s) : (void)dut->add_mocap(plan[k].m);
    (void)dut->output();
  }
  EXPECT_EQ(g_allocs.load() - before, 0);
  EXPECT_GT(dut->counters().mocap_fused, 500);
}
