// The C++ octree against brute force, also after many inserts and removes, and
// its errors for bad use (the Python tests cover the weighted metrics in depth).
#include "hhr/octree.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

using hhr::octree::Metric;
using hhr::octree::Octree;
using hhr::octree::Vec3;

namespace {

double dist(Vec3 a, Vec3 b) { return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z)); }

std::vector<double> brute(const std::vector<Vec3>& pts, const std::vector<bool>& present, Vec3 q, int k) {
  std::vector<double> d;
  for (size_t i = 0; i < pts.size(); ++i)
    if (present[i]) d.push_back(dist(pts[i], q));
  std::sort(d.begin(), d.end());
  d.resize(std::min<size_t>(d.size(), k));
  return d;
}

}  // namespace

TEST(Octree, KnnAndRadiusEqualBruteForceAfterManyInsertsAndRemoves) {
  // given a tree that has seen many random inserts and removes
  const int cap = 800;
  Octree dut({0, 0, 0}, {1, 1, 1}, cap, 4);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> pts(cap);
  std::vector<bool> present(cap, false);
  for (int step = 0; step < 10000; ++step) {
    const int i = static_cast<int>(rng() % cap);
    if (present[i]) {
      dut.remove(i);
    } else {
      pts[i] = {u(rng), u(rng), u(rng)};
      dut.insert(i, pts[i]);
    }
    present[i] = !present[i];
  }
  ASSERT_NO_THROW(dut.check());
  // when querying, then results equal brute force
  std::vector<int> ids(8);
  std::vector<double> keys(8);
  for (int t = 0; t < 100; ++t) {
    const Vec3 q{u(rng), u(rng), u(rng)};
    const int n = dut.knn(Metric::euclidean(q), 8, ids.data(), keys.data());
    const auto want = brute(pts, present, q, 8);
    ASSERT_EQ(n, static_cast<int>(want.size()));
    for (int j = 0; j < n; ++j) {
      EXPECT_NEAR(keys[j], want[j], 1e-12);
      EXPECT_NEAR(dist(pts[ids[j]], q), keys[j], 1e-12);
    }
    std::vector<int> found;
    dut.radius(q, 0.15, found);
    int expect = 0;
    for (int i = 0; i < cap; ++i) expect += present[i] && dist(pts[i], q) <= 0.15;
    EXPECT_EQ(static_cast<int>(found.size()), expect);
    for (int id : found) EXPECT_LE(dist(pts[id], q), 0.15);
  }
}

TEST(Octree, BadUseThrowsAndLeavesTheTreeIntact) {
  Octree dut({0, 0, 0}, {1, 1, 1}, 2);
  dut.insert(0, {0.1, 0.1, 0.1});
  dut.insert(1, {0.2, 0.1, 0.1});
  EXPECT_THROW(dut.insert(2, {0.3, 0.3, 0.3}), std::invalid_argument);  // overfilling
  EXPECT_THROW(dut.insert(1, {0.3, 0.3, 0.3}), std::invalid_argument);  // twice
  dut.remove(0);
  EXPECT_THROW(dut.remove(0), std::invalid_argument);                     // absent
  EXPECT_THROW(dut.insert(0, {1.5, 0, 0}), std::invalid_argument);        // outside
  EXPECT_NO_THROW(dut.check());
  EXPECT_EQ(dut.size(), 1);
}
