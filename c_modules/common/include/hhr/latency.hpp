// The one latency tracker of the c_modules mains: a process's own handling
// time (message in -> result published, wall clock, for reporting only), in
// microseconds as RIG_STATUS reports it (`latency_p50_us`, `latency_p99_us`).
// Fixed 1 us bins up to 10 ms: add() is O(1) and never allocates, a
// percentile costs one pass over the bins (once per report).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>

namespace hhr {

class LatencyTracker {
 public:
  static constexpr int kBins = 10000;  // 0..10 ms in 1 us bins; longer counts in the last bin

  void add_us(double us) {
    const int b = us < 0 ? 0 : static_cast<int>(std::min<double>(us, kBins - 1));
    ++bins_[b];
    ++n_;
  }
  // The p-quantile (0..1) in whole microseconds: the upper edge of its bin
  // (a 3.2 us sample reads 4); 0 when nothing was added.
  int64_t percentile_us(double p) const {
    if (n_ == 0) return 0;
    const int64_t want = static_cast<int64_t>(p * static_cast<double>(n_ - 1)) + 1;
    int64_t acc = 0;
    for (int b = 0; b < kBins; ++b)
      if ((acc += bins_[b]) >= want) return b + 1;
    return kBins;
  }
  int64_t count() const { return n_; }
  void clear() { bins_.fill(0), n_ = 0; }

 private:
  std::array<int64_t, kBins> bins_{};
  int64_t n_ = 0;
};

}  // namespace hhr
