// The ESKF's covariance propagation and pose update, written block-sparse:
// the transition and measurement Jacobians are mostly identity and zero, so the
// dense 16x16 products (2 x 4096 multiply-adds) are never formed.
#include "hhr/eskf/core.hpp"

namespace hhr::eskf {

namespace {

void add_half_q(MatN& P, const TransitionSums& s, const Noise& n, bool clock_state) {
  const double h = 0.5 * s.T;
  P.diagonal().segment<3>(kV).array() += n.accel * n.accel * h;
  P.diagonal().segment<3>(kTh).array() += n.gyro * n.gyro * h;
  P.diagonal().segment<3>(kAb).array() += n.accel_bias * n.accel_bias * h;
  P.diagonal().segment<3>(kBg).array() += n.gyro_bias * n.gyro_bias * h;
  if (clock_state) P(kTau, kTau) += n.clock * n.clock * h;
}

}  // namespace

void propagate_covariance(MatN& P, const TransitionSums& s, const Noise& n, bool clock_state) {
  if (s.T <= 0) return;
  add_half_q(P, s, n, clock_state);
  const Mat3 Sff = skew(s.S_ff), Sf = skew(s.S_f);
  // FP = F * P, row blocks (right-hand sides read the original P).
  MatN FP = P;
  FP.middleRows<3>(kP).noalias() += s.T * P.middleRows<3>(kV) - Sff * P.middleRows<3>(kTh) -
                                    s.S_RR * P.middleRows<3>(kAb) + s.C_pg * P.middleRows<3>(kBg);
  FP.middleRows<3>(kV).noalias() +=
      -Sf * P.middleRows<3>(kTh) - s.S_R * P.middleRows<3>(kAb) + s.C_vg * P.middleRows<3>(kBg);
  FP.middleRows<3>(kTh).noalias() -= s.S_R * P.middleRows<3>(kBg);
  // P = FP * F^T, column blocks.
  P = FP;
  P.middleCols<3>(kP).noalias() += s.T * FP.middleCols<3>(kV) - FP.middleCols<3>(kTh) * Sff.transpose() -
                                   FP.middleCols<3>(kAb) * s.S_RR.transpose() +
                                   FP.middleCols<3>(kBg) * s.C_pg.transpose();
  P.middleCols<3>(kV).noalias() += -FP.middleCols<3>(kTh) * Sf.transpose() -
                                   FP.middleCols<3>(kAb) * s.S_R.transpose() +
                                   FP.middleCols<3>(kBg) * s.C_vg.transpose();
  P.middleCols<3>(kTh).noalias() -= FP.middleCols<3>(kBg) * s.S_R.transpose();
  add_half_q(P, s, n, clock_state);
}

MatN transition_matrix(const TransitionSums& s) {
  MatN F = MatN::Identity();
  F.block<3, 3>(kP, kV) = s.T * Mat3::Identity();
  F.block<3, 3>(kP, kTh) = -skew(s.S_ff);
  F.block<3, 3>(kP, kAb) = -s.S_RR;
  F.block<3, 3>(kP, kBg) = s.C_pg;
  F.block<3, 3>(kV, kTh) = -skew(s.S_f);
  F.block<3, 3>(kV, kAb) = -s.S_R;
  F.block<3, 3>(kV, kBg) = s.C_vg;
  F.block<3, 3>(kTh, kBg) = -s.S_R;
  return F;
}

Vec6 pose_innovation(const Nominal& x, const PoseMeas& z, const MarkerGeometry& g) {
  Vec6 nu;
  nu.head<3>() = z.p - (x.p + x.q * g.r_b);
  nu.tail<3>() = quat_log(z.q * (x.q * g.q_bm).conjugate());
  return nu;
}

namespace {
// d h / d t at x: marker velocity and world angular rate (the clock-offset column is minus this).
void pose_rate(const Nominal& x, const MarkerGeometry& g, const Vec3& omega_b, Vec3& Rr, Vec3& hdot_p,
               Vec3& hdot_r) {
  const Mat3 R = x.q.toRotationMatrix();
  Rr = R * g.r_b;
  hdot_r = R * omega_b;
  hdot_p = x.v + hdot_r.cross(Rr);
}
}  // namespace

Eigen::Matrix<double, 6, kN> pose_jacobian(const Nominal& x, const MarkerGeometry& g, const Vec3& omega_b) {
  Vec3 Rr, hp, hr;
  pose_rate(x, g, omega_b, Rr, hp, hr);
  Eigen::Matrix<double, 6, kN> H = Eigen::Matrix<double, 6, kN>::Zero();
  H.block<3, 3>(0, kP).setIdentity();
  H.block<3, 3>(0, kTh) = -skew(Rr);
  H.block<3, 3>(3, kTh).setIdentity();
  H.block<3, 1>(0, kTau) = -hp;
  H.block<3, 1>(3, kTau) = -hr;
  return H;
}

FuseResult fuse_pose(const Nominal& x, MatN& P, const PoseMeas& z, const MarkerGeometry& g, const Vec3& omega_b,
                     double sigma_p, double sigma_r, double gate2, bool clock_state) {
  Vec3 Rr, hp, hr;
  pose_rate(x, g, omega_b, Rr, hp, hr);
  if (!clock_state) hp.setZero(), hr.setZero();
  const Mat3 K = skew(Rr);
  const Vec6 nu = pose_innovation(x, z, g);

  // PHt = P H^T, with H = [I 0 -K 0 0 -hp; 0 0 I 0 0 -hr].
  Eigen::Matrix<double, kN, 6> PHt;
  PHt.leftCols<3>().noalias() = P.middleCols<3>(kP) + P.middleCols<3>(kTh) * K - P.col(kTau) * hp.transpose();
  PHt.rightCols<3>().noalias() = P.middleCols<3>(kTh) - P.col(kTau) * hr.transpose();
  Mat6 S;
  S.topRows<3>().noalias() = PHt.middleRows<3>(kP) - K * PHt.middleRows<3>(kTh) -
                             hp * PHt.row(kTau);
  S.bottomRows<3>().noalias() = PHt.middleRows<3>(kTh) - hr * PHt.row(kTau);
  S.diagonal().head<3>().array() += sigma_p * sigma_p;
  S.diagonal().tail<3>().array() += sigma_r * sigma_r;

  Eigen::LLT<Mat6> llt(S);
  FuseResult r;
  if (llt.info() != Eigen::Success) return r;  // not positive definite: refuse, caller counts it
  // Explicit S^-1 (6x6) so that the rest are fixed-size products Eigen unrolls.
  const Mat6 Sinv = llt.solve(Mat6::Identity());
  const Vec6 Sinv_nu = Sinv * nu;
  r.mahalanobis2 = nu.dot(Sinv_nu);
  if (gate2 > 0 && r.mahalanobis2 > gate2) return r;
  r.accepted = true;
  r.dx.noalias() = PHt * Sinv_nu;
  if (!clock_state) r.dx(kTau) = 0;
  // P <- P - K S K^T = P - PHt S^-1 PHt^T, kept exactly symmetric.
  // lazyProduct: at these sizes Eigen would otherwise take its blocked GEMM path,
  // whose packing costs more than the arithmetic.
  const Eigen::Matrix<double, kN, 6> gain = PHt.lazyProduct(Sinv);
  P.noalias() -= gain.lazyProduct(PHt.transpose());
  P.triangularView<Eigen::StrictlyLower>() = P.transpose();  // mirror: exactly symmetric
  return r;
}

}  // namespace hhr::eskf
