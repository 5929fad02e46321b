// Rotary delta stage (Clavel): closed-form inverse and forward kinematics,
// joint limits, reachability and singularity measures. Pure: no I/O, no heap.
//
// Delta base frame D (see c_modules/ik/README.md): origin at the centre of the
// base triangle, in the plane of the three motor axes; +z points from the base
// towards the moving platform; arm i (i = 0, 1, 2) lies at azimuth
// phi_i = i * 120 deg from +x about +z. The platform only translates, so its
// pose is its centre P in D. Upper-arm angle alpha_i is measured from the base
// plane (outwards along the arm's radial direction), positive towards the
// platform; alpha = 0 has the upper arm pointing straight out.
#pragma once

#include <Eigen/Core>

namespace hhr::ik {

struct DeltaGeometry {
  // Motor axes lie along the edges of the base triangle (axis distance from
  // the centre = side / (2 sqrt 3)); the forearms meet the platform at the
  // vertices of the effector triangle (distance = side / sqrt 3). With the
  // thesis robot's sides this makes r = (R_base - R_eff) / L_A ~ 0.01 ~ 0.
  double base_side_m = 0.121244;
  double effector_side_m = 0.058095;
  double upper_arm_m = 0.133;  // L_A
  double forearm_m = 0.135;    // L_B
  double alpha_min_rad = -4.0 * 3.14159265358979323846 / 180.0;
  double alpha_max_rad = 90.0 * 3.14159265358979323846 / 180.0;
  // Angle between a forearm and its elbow hinge axis; 90 deg when the
  // parallelogram is a rectangle, 0 when it has collapsed.
  double parallelogram_min_rad = 30.0 * 3.14159265358979323846 / 180.0;
  // Below this conditioning (see DeltaKinematics::conditioning) a pose counts
  // as singular and the IK refuses it.
  double min_conditioning = 0.02;
};

enum class DeltaStatus : int {
  kOk = 0,
  kUnreachable = 1,        // forearm cannot reach the elbow circle of some arm
  kJointLimit = 2,         // some alpha outside [alpha_min, alpha_max]
  kParallelogramLimit = 3, // some forearm too close to its hinge axis
  kSingular = 4,           // too close to a type-1 or type-2 singularity
  kInvalidInput = 5,       // non-finite input
};

const char* to_string(DeltaStatus s);

class DeltaKinematics {
 public:
  explicit DeltaKinematics(const DeltaGeometry& g);

  // Platform centre P (m, frame D) -> alpha (rad). Writes alpha even when a
  // limit is violated (if the pose is geometrically reachable), so callers can
  // see which limit; only kOk means "command this".
  DeltaStatus inverse(const Eigen::Vector3d& p, double alpha[3]) const;

  // Like inverse() but also returns the conditioning in [0, 1] (min of the
  // type-1 measure S_i / L_B and the type-2 measure |det[f1 f2 f3]| of the unit
  // forearm vectors); ~2x more arithmetic, same trig.
  DeltaStatus inverse(const Eigen::Vector3d& p, double alpha[3], double* conditioning) const;

  // alpha (rad) -> platform centre P (m, frame D). Chooses the assembly mode
  // that inverse() produces (every forearm on the platform side of its upper
  // arm). Fails with kUnreachable when the three forearm spheres do not meet.
  // Does not check joint limits (see within_limits()).
  DeltaStatus forward(const double alpha[3], Eigen::Vector3d* p) const;

  bool within_limits(const double alpha[3]) const;

  const DeltaGeometry& geometry() const { return g_; }
  double base_radius_m() const { return rb_; }
  double effector_radius_m() const { return re_; }

 private:
  DeltaGeometry g_;
  double rb_, re_, d_;      // base axis radius, effector joint radius, rb - re
  double la2_m_lb2_;        // L_A^2 - L_B^2
  double inv_2la_;          // 1 / (2 L_A)
  double b_max_;            // max |forearm component along the hinge axis| = L_B cos(parallelogram_min)
  double cphi_[3], sphi_[3];
};

}  // namespace hhr::ik
