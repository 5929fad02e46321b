// The spray planner's C++ hot loops against direct formulas and brute force
// (the Python tests hold them against the numpy reference, decision by decision).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "hhr/spray_planner.hpp"

namespace sp = hhr::spray;

TEST(GaussRow, EqualsTheDirectExponentialAndCutsOff) {
  for (double x0 : {-9.0, -3.3, -0.2, 0.0, 0.7, 4.1, 12.0}) {
    for (double delta : {-0.9, -0.44, -0.05, 0.3, 1.2}) {
      const int n = 40;
      std::vector<float> out(n, -1.0f);
      sp::gauss_row(x0, delta, n, 30.0, out.data(), 1);
      for (int k = 0; k < n; ++k) {
        const double x = x0 + k * delta;
        const double want = x * x < 30.0 ? std::exp(-x * x) : 0.0;
        if (want == 0.0)
          EXPECT_EQ(out[k], 0.0f) << "x0 " << x0 << " delta " << delta << " k " << k;
        else
          EXPECT_NEAR(out[k], want, 2e-7 * want) << "x0 " << x0 << " delta " << delta << " k " << k;
      }
    }
  }
}

TEST(GaussRow, StridedOutputTouchesOnlyItsColumn) {
  std::vector<float> out(3 * 5, 7.0f);
  sp::gauss_row(0.0, 0.5, 5, 30.0, out.data() + 1, 3);
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(out[3 * k], 7.0f);
    EXPECT_EQ(out[3 * k + 2], 7.0f);
    EXPECT_NEAR(out[3 * k + 1], std::exp(-0.25 * k * k), 1e-7);
  }
}

TEST(ExpInplace, BothWidthsMatchStdExpWithinFourUlp) {
  // every length up to a few lanes (the tails), over the range the planner uses (0 .. -500)
  for (bool avx2 : {true, false}) {
    for (size_t n = 0; n <= 11; ++n) {
      std::vector<double> x(n);
      for (size_t i = 0; i < n; ++i) x[i] = -500.0 * static_cast<double>(i * i) / 121.0 - 0.37 * i;
      std::vector<double> y = x;
      sp::exp_inplace(y.data(), n, avx2);
      for (size_t i = 0; i < n; ++i) {
        const double want = std::exp(x[i]);
        EXPECT_NEAR(y[i], want, 4 * std::numeric_limits<double>::epsilon() * want) << "avx2 " << avx2 << " i " << i;
      }
    }
  }
}

TEST(GaussBatch, EachRowIsTheRowAlone) {
  // rows of every kind in one batch (an odd count of exponents, so the vector exp has a
  // tail; a row all beyond the cutoff; an empty row) give what gauss_row gives for each
  struct R {
    double x0, delta;
    int n;
  };
  const std::vector<R> rows = {{-3.3, 0.3, 40}, {12.0, -0.05, 40}, {0.7, -0.9, 1}, {0.0, 0.0, 7}, {2.0, 0.4, 0},
                               {-9.0, 1.2, 33}};
  sp::GaussBatch batch;
  for (int rep = 0; rep < 2; ++rep) {   // reused after clear()
    batch.clear();
    for (const R& r : rows) batch.add(r.x0, r.delta, r.n, 30.0);
    batch.exponentiate();
    for (size_t i = 0; i < rows.size(); ++i) {
      std::vector<float> got(rows[i].n + 1, -1.0f), alone(rows[i].n + 1, -1.0f);
      batch.fill(i, got.data(), 1);
      sp::gauss_row(rows[i].x0, rows[i].delta, rows[i].n, 30.0, alone.data(), 1);
      EXPECT_EQ(got, alone) << "row " << i;
      EXPECT_EQ(got.back(), -1.0f) << "row " << i << " wrote past its end";
    }
  }
}

// brute force over every level sequence
double brute(const std::vector<double>& W, int K, int J, int D, int j0, int m0, int sc, const std::vector<int>& mv,
             std::vector<int>& best) {
  double top = -std::numeric_limits<double>::infinity();
  std::vector<int> seq(K, 0);
  const int total = static_cast<int>(std::pow(D, K));
  for (int code = 0; code < total; ++code) {
    int x = code;
    for (int k = 0; k < K; ++k) {
      seq[k] = x % D;
      x /= D;
    }
    int j = j0, m_in = m0;
    double sum = 0;
    bool ok = true;
    for (int k = 0; k < K && ok; ++k) {
      const int m = seq[k];
      if (std::abs(m - m_in) > sc || j + mv[m] < 0 || j + mv[m] >= J) {
        ok = false;
        break;
      }
      sum += W[(k * J + j) * D + m];
      j += mv[m];
      m_in = m;
    }
    if (ok && sum > top) {
      top = sum;
      best = seq;
    }
  }
  return top;
}

TEST(BestPath, EqualsBruteForceOnRandomGraphs) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0, 1);
  for (int trial = 0; trial < 30; ++trial) {
    const int K = 2 + trial % 4, J = 4 + trial % 5, D = (trial % 2) ? 3 : 5, sc = 1 + trial % 2;
    std::vector<int> mv(D);
    for (int m = 0; m < D; ++m) mv[m] = m - (D - 1) / 2;
    std::vector<double> W(K * J * D);
    for (int k = 0; k < K; ++k)
      for (int j = 0; j < J; ++j)
        for (int m = 0; m < D; ++m)
          W[(k * J + j) * D + m] = (j + mv[m] < 0 || j + mv[m] >= J) ? -std::numeric_limits<double>::infinity() : U(rng);
    const int j0 = trial % J, m0 = (D - 1) / 2;
    std::vector<int> want;
    const double top = brute(W, K, J, D, j0, m0, sc, mv, want);
    std::vector<int> got(K);
    const double total = sp::best_path(W.data(), K, J, D, j0, m0, sc, mv.data(), got.data());
    EXPECT_NEAR(total, top, 1e-12) << "trial " << trial;
    EXPECT_EQ(got, want) << "trial " << trial;
  }
}

TEST(FrontClear, ConvexFacesAreClearAndAFaceInAHollowIsNot) {
  // a unit floor at z = 0 and a wall along x = 1 rising to z = 1
  const double V[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 1, 0, 1, 1, 1, 1};
  const double C[] = {1.0 / 3, 1.0 / 3, 0,   1, 0.5, 0.5,   1, 0.5, 0.5};
  const double N[] = {0, 0, 1,   1, 0, 0,   -1, 0, 0};
  uint8_t out[3];
  sp::front_clear(6, V, 3, C, N, 1e-9, out);
  EXPECT_FALSE(out[0]);   // the floor, facing up: the wall's top is above its plane
  EXPECT_TRUE(out[1]);    // the wall's outside: nothing at x > 1
  EXPECT_FALSE(out[2]);   // the wall's inside: the floor lies at x < 1
}

TEST(SimulateSegment, OpensOnNeedAddsWhatItScoresAndStaysShutWhenFull) {
  // one face 10 cm ahead on the spray axis, facing the nozzle
  sp::Snapshot snap{{0, 0, 0}, {1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}};
  const double C[] = {0.1, 0, 0}, N[] = {-1, 0, 0}, A[] = {1e-5}, P[] = {1.0};
  const double a[] = {0}, b[] = {0}, c[] = {0.1};
  const uint8_t vis[] = {1};
  sp::SegmentParams p{10, 0.1, 0.08, 1e-3, 1.0, 4.0, 0, 0.0, 0.0};
  double paint[] = {0.0};
  std::vector<uint8_t> on(10);
  const double score = sp::simulate_segment(1, C, N, A, P, a, b, c, vis, paint, snap, p, on.data());
  // density per step: flow dt N(0)N(0) / c^2 = 1e-4 / (2 pi 0.0064) / 0.01
  const double per_step = 1e-3 * 0.01 / (2 * M_PI * 0.0064) / 0.01;
  EXPECT_TRUE(on[0]);
  int n_on = 0;
  for (auto x : on) n_on += x;
  EXPECT_NEAR(paint[0], n_on * per_step, 1e-12);
  EXPECT_GT(score, 0);
  double full[] = {1.0};
  const double s2 = sp::simulate_segment(1, C, N, A, P, a, b, c, vis, full, snap, p, on.data());
  for (auto x : on) EXPECT_FALSE(x);
  EXPECT_EQ(s2, 0.0);
  EXPECT_EQ(full[0], 1.0);
  // hidden: nothing
  const uint8_t hid[] = {0};
  double p0[] = {0.0};
  sp::simulate_segment(1, C, N, A, P, a, b, c, hid, p0, snap, p, on.data());
  EXPECT_EQ(p0[0], 0.0);
}

TEST(Sample, BilinearAndClampedAtTheEdges) {
  // F = s + 10 t on a 3 x 4 grid: bilinear is exact for it
  const int nS = 3, nT = 4;
  std::vector<double> F(nS * nT);
  for (int i = 0; i < nS; ++i)
    for (int j = 0; j < nT; ++j) F[i * nT + j] = i + 10.0 * j;
  sp::MapGrid m{0.0, 1.0, 0.0, 1.0, nS, nT};
  EXPECT_NEAR(sp::sample(m, F.data(), 1.25, 2.5), 1.25 + 25.0, 1e-12);
  EXPECT_NEAR(sp::sample(m, F.data(), -5.0, 0.0), 0.0, 1e-12);
  EXPECT_NEAR(sp::sample(m, F.data(), 99.0, 99.0), 2.0 + 30.0, 1e-4);
}
