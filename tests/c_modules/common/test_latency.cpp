// The latency tracker of the mains: microseconds, bin upper edges, clear per report.
#include <gtest/gtest.h>

#include "hhr/latency.hpp"

TEST(Latency, PercentilesInMicroseconds) {
  hhr::LatencyTracker t;
  EXPECT_EQ(t.percentile_us(0.5), 0);  // nothing yet
  for (int i = 0; i < 98; ++i) t.add_us(3.2);
  t.add_us(250.0);
  t.add_us(99999.0);  // beyond 10 ms: counted in the last bin
  EXPECT_EQ(t.count(), 100);
  EXPECT_EQ(t.percentile_us(0.5), 4);  // the upper edge of the 3..4 us bin
  EXPECT_EQ(t.percentile_us(0.99), 251);
  EXPECT_EQ(t.percentile_us(1.0), hhr::LatencyTracker::kBins);
  t.clear();
  EXPECT_EQ(t.count(), 0);
  EXPECT_EQ(t.percentile_us(0.99), 0);
  t.add_us(-1.0);  // a clock step backwards is not a crash
  EXPECT_EQ(t.percentile_us(0.5), 1);
}
