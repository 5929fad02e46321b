// Fixed-capacity ring buffer addressed by absolute sequence numbers.
//
// Storage is a std::array inside the object: allocated once with its owner,
// never on push. Like PX4's RingBuffer it cannot be copied by accident in the
// per-sample path (copying is allowed explicitly for tests and the bench's
// zero-latency twin, which copy whole filters once).
#pragma once

#include <array>
#include <cassert>
#include <cstddef>
#include <cstdint>

namespace hhr::eskf {

template <typename T, std::size_t N>
class RingBuffer {
  static_assert(N > 0 && (N & (N - 1)) == 0, "capacity must be a power of two (cheap modulo)");

 public:
  static constexpr std::size_t capacity() { return N; }

  // Sequence number of the oldest / one past the newest element.
  uint64_t begin_seq() const { return begin_; }
  uint64_t end_seq() const { return end_; }
  std::size_t size() const { return static_cast<std::size_t>(end_ - begin_); }
  bool empty() const { return end_ == begin_; }
  bool contains(uint64_t seq) const { return seq >= begin_ && seq < end_; }

  // Appends, overwriting the oldest element when full; returns the new element.
  T& push_back(const T& v) {
    if (size() == N) ++begin_;
    T& slot = data_[end_ & (N - 1)];
    slot = v;
    ++end_;
    return slot;
  }
  T& at(uint64_t seq) {
    assert(contains(seq));
    return data_[seq & (N - 1)];
  }
  const T& at(uint64_t seq) const {
    assert(contains(seq));
    return data_[seq & (N - 1)];
  }
  T& back() { return at(end_ - 1); }
  const T& back() const { return at(end_ - 1); }
  T& front() { return at(begin_); }
  const T& front() const { return at(begin_); }

  // Drops every element with sequence number > seq (keeps seq itself).
  void truncate_after(uint64_t seq) {
    if (seq + 1 < end_) end_ = seq + 1 < begin_ ? begin_ : seq + 1;
  }
  // Drops every element with sequence number < seq.
  void drop_before(uint64_t seq) {
    if (seq > begin_) begin_ = seq > end_ ? end_ : seq;
  }
  void clear() { begin_ = end_; }

 private:
  std::array<T, N> data_{};
  uint64_t begin_ = 0, end_ = 0;
};

}  // namespace hhr::eskf
