// TOML -> ProcessConfig: the keys of config/eskf.toml, read by the common
// checked-TOML reader (hhr/config.hpp, c_modules/common).
#include "hhr/eskf/config.hpp"

#include <cmath>

#include "hhr/config.hpp"

namespace hhr::eskf {

namespace {

namespace cfg = hhr::config;

cfg::Key quat_key(const char* name, Quat& dst, const char* doc) {
  return cfg::custom(
      name, doc,
      [&dst](const cfg::Value& v) -> std::string {
        double q[4];
        if (std::string e = cfg::read_numbers(v, q, 4); !e.empty()) return e;
        Quat u(q[0], q[1], q[2], q[3]);
        if (std::abs(u.norm() - 1.0) > 1e-3) return "expected a unit quaternion w, x, y, z";
        dst = u.normalized();
        return "";
      },
      [&dst] {
        return "[" + cfg::show_number(dst.w()) + ", " + cfg::show_number(dst.x()) + ", " + cfg::show_number(dst.y()) +
               ", " + cfg::show_number(dst.z()) + "]";
      });
}

std::vector<cfg::Key> keys(ProcessConfig& c, std::string& method) {
  Config& f = c.filter;
  return {
      cfg::string("channels.imu", c.imu_channel, "IMU input channel (hhr.imu_t)"),
      cfg::string("channels.mocap", c.mocap_channel, "mocap input channel (hhr.rigid_body_t)"),
      cfg::string("channels.state", c.state_channel, "state output channel (hhr.state2_t)"),
      cfg::string("process.name", c.process_name, "name in RIG_STATUS"),
      cfg::integer("process.rt_priority", c.rt_priority, "SCHED_FIFO priority (1-99) if permitted, 0 = normal"),
      cfg::string("delay.method", method, "none | nearest | replay"),
      cfg::number("delay.max_delay_s", f.max_delay_s, "poses captured longer ago are too old, s"),
      cfg::number("delay.late_after_s", f.late_after_s, "arrival later than this after capture counts as late, s"),
      cfg::number("delay.anchor_max_s", f.anchor_max_s, "covariance propagated at least this often without poses, s"),
      cfg::number("filter.gravity_mps2", f.gravity_mps2, "known gravity along -z of the mocap world, m/s^2"),
      cfg::number("noise.accel", f.noise.accel, "accelerometer white noise, m/s^2/sqrt(Hz)"),
      cfg::number("noise.gyro", f.noise.gyro, "gyro white noise, rad/s/sqrt(Hz)"),
      cfg::number("noise.accel_bias", f.noise.accel_bias, "accelerometer bias random walk, m/s^3/sqrt(Hz)"),
      cfg::number("noise.gyro_bias", f.noise.gyro_bias, "gyro bias random walk, rad/s^2/sqrt(Hz)"),
      cfg::number("noise.clock", f.noise.clock, "clock offset random walk, s/sqrt(s)"),
      cfg::number("mocap.pos_std_m", f.mocap_pos_std_m, "mocap position noise, m"),
      cfg::number("mocap.rot_std_rad", f.mocap_rot_std_rad, "mocap orientation noise, rad"),
      cfg::number("mocap.gate_chi2", f.gate_chi2, "Mahalanobis gate (chi-square, 6 dof); 0 disables"),
      cfg::numbers("mocap.marker_pos_m", f.marker.r_b.data(), 3, "marker-frame origin in the IMU frame, m"),
      quat_key("mocap.marker_quat", f.marker.q_bm, "marker frame -> IMU frame, w x y z"),
      cfg::integer("init.poses", f.init_poses, "tracked poses needed to initialise"),
      cfg::number("init.max_gap_s", f.init_max_gap_s, "max time between the init poses, s"),
      cfg::number("init.vel_std_mps", f.init_vel_std_mps, "initial velocity std, m/s"),
      cfg::number("init.accel_bias_std", f.init_accel_bias_std, "initial accelerometer bias std, m/s^2"),
      cfg::number("init.gyro_bias_std", f.init_gyro_bias_std, "initial gyro bias std, rad/s"),
      cfg::number("imu.accel_max_mps2", f.imu_accel_max_mps2, "larger |accel| components are rejected, m/s^2"),
      cfg::number("imu.gyro_max_rps", f.imu_gyro_max_rps, "larger |gyro| components are rejected, rad/s"),
      cfg::number("imu.max_dt_s", f.imu_max_dt_s, "IMU gap that forces a reset, s"),
      cfg::integer("reset.after_gated", f.reset_after_gated, "consecutive gated poses that mean divergence"),
      cfg::number("reset.max_speed_mps", f.max_speed_mps, "faster means divergence, m/s"),
      cfg::number("reset.max_pos_std_m", f.max_pos_std_m, "larger position std means reset, m"),
      cfg::number("status.stale_after_s", f.stale_after_s, "MOCAP_STALE when no pose fused for this long, s"),
      cfg::boolean("clock.estimate", f.estimate_clock_offset, "estimate the mocap clock offset (replay only)"),
      cfg::number("clock.offset_init_s", f.clock_offset_init_s, "initial offset estimate, s"),
      cfg::number("clock.offset_std_s", f.clock_offset_std_s, "prior std of the offset, s"),
  };
}

}  // namespace

std::string load_config(const std::string& path, const std::vector<std::string>& overrides, ProcessConfig& out) {
  ProcessConfig c;
  std::string method = to_string(c.filter.delay);
  if (std::string e = cfg::load(path, overrides, keys(c, method)); !e.empty()) return e;
  if (!parse_delay_method(method.c_str(), c.filter.delay))
    return "delay.method: expected none, nearest or replay (got '" + method + "')";
  if (std::string e = c.filter.validate(); !e.empty()) return (path.empty() ? "config" : path) + ": " + e;
  if (c.rt_priority < 0 || c.rt_priority > 99)
    return (path.empty() ? "config" : path) + ": process.rt_priority must be 0..99, got " + std::to_string(c.rt_priority);
  out = c;
  return "";
}

std::string describe_config(const ProcessConfig& in) {
  ProcessConfig c = in;
  std::string method = to_string(c.filter.delay);
  return cfg::describe(keys(c, method));
}

}  // namespace hhr::eskf
