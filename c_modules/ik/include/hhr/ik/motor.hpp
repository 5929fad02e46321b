// Joint angle <-> motor encoder counts for the five-axis robot's delta drives
// (thesis ch. 3.3.1): a CUI AMT102 encoder on the motor (8192 counts per motor
// revolution: 2048 lines x4 quadrature; the thesis text's "8196" is a typo)
// driving the upper arm through an 89/24 belt reduction.
#pragma once

#include <cmath>
#include <cstdint>

namespace hhr::ik {

struct MotorConfig {
  double counts_per_rev = 8192.0;    // encoder counts per motor revolution
  double reduction = 89.0 / 24.0;    // motor revolutions per arm revolution
  double zero_counts[3] = {0, 0, 0}; // encoder reading at alpha = 0, per arm (from homing)
  double direction[3] = {1, 1, 1};   // +1 or -1: counts increase with alpha or against it
};

class MotorConversion {
 public:
  explicit MotorConversion(const MotorConfig& c) : c_(c), k_(c.counts_per_rev * c.reduction / (2.0 * M_PI)) {}
  // Exact (fractional) counts; the drives take them as float position set-points.
  double counts(int arm, double alpha_rad) const { return c_.zero_counts[arm] + c_.direction[arm] * k_ * alpha_rad; }
  // Nearest whole count.
  int64_t counts_rounded(int arm, double alpha_rad) const { return std::llround(counts(arm, alpha_rad)); }
  double alpha(int arm, double counts) const { return (counts - c_.zero_counts[arm]) / (c_.direction[arm] * k_); }
  double counts_per_rad() const { return k_; }
  // One count at the arm, rad: 2 pi / (8192 * 89/24) = 0.2068 mrad.
  double resolution_rad() const { return 1.0 / k_; }

 private:
  MotorConfig c_;
  double k_;
};

}  // namespace hhr::ik
