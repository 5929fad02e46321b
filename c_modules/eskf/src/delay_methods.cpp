// The three ways of fusing a late mocap pose (Config::delay, README "Delay
// methods"), one function each. Filter::add_mocap has already screened the
// pose (screen_mocap) and buffered it at meas_[i].
#include <algorithm>
#include <cmath>

#include "hhr/eskf/filter.hpp"

namespace hhr::eskf {

// none: fuse as if captured now (the baseline the thesis improves on).
MocapResult Filter::fuse_at_newest(int i) {
  fuse_here(meas_[i], cursor_.x, cursor_.w - cursor_.x.bg, cursor_.t);
  return meas_[i].accepted ? MocapResult::Fused : MocapResult::Gated;
}

// nearest (eq. 3.17-3.20): linearise at the buffered state nearest the capture
// time (no interpolation), then correct the states buffered after it too.
MocapResult Filter::fuse_at_nearest(int i) {
  const double tm = meas_time(meas_[i]);
  const uint64_t lo = std::max(slots_.begin_seq(), init_slot_);
  uint64_t best = cursor_.slot;
  for (uint64_t k = cursor_.slot;; --k) {
    if (std::abs(slots_.at(k).t - tm) < std::abs(slots_.at(best).t - tm)) best = k;
    if (slots_.at(k).t <= tm || k == lo) break;
  }
  const Slot& s = slots_.at(best);
  const Nominal lin = s.x;  // copy: fuse_here writes the cursor, the slot may be the head
  fuse_here(meas_[i], lin, s.w - lin.bg, tm);
  if (!meas_[i].accepted) return MocapResult::Gated;
  // Eq. 3.20 applied to the buffered states after the capture time too: with
  // 13 ms latency and 10 ms between poses, the next pose is compared with a
  // state captured before this correction was applied, and would count the
  // same error twice (overshoot, then gating and resets).
  const VecN dx = last_dx_;
  for (uint64_t k = best + 1; k < cursor_.slot; ++k) inject(slots_.at(k).x, dx);
  slots_.at(cursor_.slot).x = cursor_.x;
  return MocapResult::Fused;
}

// replay: rewind to the newest snapshot before the capture time, then
// re-propagate the buffered IMU samples, fusing every buffered pose in order.
MocapResult Filter::fuse_by_replay(int i) {
  const double tm = meas_time(meas_[i]);
  if (tm > cursor_.t) return MocapResult::Pending;  // captured after the newest IMU sample
  uint64_t k = snaps_.end_seq();
  bool found = false;
  while (k > snaps_.begin_seq()) {
    --k;
    if (snaps_.at(k).c.t < tm) {
      found = true;
      break;
    }
  }
  if (!found || !slots_.contains(snaps_.at(k).c.slot)) {
    for (int j = i + 1; j < n_meas_; ++j) meas_[j - 1] = meas_[j];
    --n_meas_;
    if (next_meas_ > i) --next_meas_;
    ++counters_.mocap_too_old;
    return MocapResult::TooOld;
  }
  const Snapshot& snap = snaps_.at(k);
  cursor_ = snap.c;
  P_ = snap.P;
  sums_.reset();
  snaps_.truncate_after(k);
  // Re-fuse every pose after the snapshot's; the ones before are in it already.
  timeline_stamp_us_ = snap.fused_stamp_us;
  next_meas_ = 0;
  while (next_meas_ < n_meas_ && meas_[next_meas_].stamp_us <= timeline_stamp_us_) ++next_meas_;
  const int64_t stamp = meas_[i].stamp_us;
  advance_to(slots_.end_seq() - 1);
  ++counters_.replays;
  for (int j = 0; j < n_meas_; ++j)
    if (meas_[j].stamp_us == stamp && meas_[j].accepted) return MocapResult::Fused;
  return MocapResult::Gated;
}

}  // namespace hhr::eskf
