// TOML -> ProcessConfig with toml++ (Debian's libtomlplusplus-dev: a
// maintained, header-only TOML 1.0 parser with good error positions).
#include "hhr/eskf/config.hpp"

#include <functional>
#include <map>
#include <sstream>

#include <toml++/toml.h>

namespace hhr::eskf {

namespace {

using Setter = std::function<std::string(const toml::node&)>;  // "" or what is wrong

struct Key {
  std::string name;
  std::string doc;
  Setter set;
  std::function<std::string()> show;
};

std::string num_str(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

Key dbl(const char* name, double& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            if (auto v = n.value<double>()) return dst = *v, "";
            return "expected a number";
          },
          [&dst] { return num_str(dst); }};
}
Key integer(const char* name, int& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            if (!n.is_integer()) return "expected an integer";
            dst = static_cast<int>(*n.value<int64_t>());
            return "";
          },
          [&dst] { return std::to_string(dst); }};
}
Key boolean(const char* name, bool& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            if (!n.is_boolean()) return "expected true or false";
            dst = *n.value<bool>();
            return "";
          },
          [&dst] { return dst ? "true" : "false"; }};
}
Key str(const char* name, std::string& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            if (!n.is_string()) return "expected a string";
            dst = *n.value<std::string>();
            if (dst.empty()) return "must not be empty";
            return "";
          },
          [&dst] { return "\"" + dst + "\""; }};
}
template <int N>
std::string read_array(const toml::node& n, double (&out)[N]) {
  const toml::array* a = n.as_array();
  if (!a || a->size() != N) return "expected an array of " + std::to_string(N) + " numbers";
  for (int i = 0; i < N; ++i) {
    auto v = (*a)[i].value<double>();
    if (!v) return "expected an array of " + std::to_string(N) + " numbers";
    out[i] = *v;
  }
  return "";
}
Key vec3(const char* name, Vec3& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            double v[3];
            std::string e = read_array<3>(n, v);
            if (e.empty()) dst = Vec3(v[0], v[1], v[2]);
            return e;
          },
          [&dst] { return "[" + num_str(dst.x()) + ", " + num_str(dst.y()) + ", " + num_str(dst.z()) + "]"; }};
}
Key quat(const char* name, Quat& dst, const char* doc) {
  return {name, doc,
          [&dst](const toml::node& n) -> std::string {
            double v[4];
            std::string e = read_array<4>(n, v);
            if (!e.empty()) return e;
            Quat q(v[0], v[1], v[2], v[3]);
            if (std::abs(q.norm() - 1.0) > 1e-3) return "expected a unit quaternion w, x, y, z";
            dst = q.normalized();
            return "";
          },
          [&dst] {
            return "[" + num_str(dst.w()) + ", " + num_str(dst.x()) + ", " + num_str(dst.y()) + ", " + num_str(dst.z()) +
                   "]";
          }};
}

std::vector<Key> keys(ProcessConfig& c, std::string& method) {
  Config& f = c.filter;
  return {
      str("channels.imu", c.imu_channel, "IMU input channel (hhr.imu_t)"),
      str("channels.mocap", c.mocap_channel, "mocap input channel (hhr.rigid_body_t)"),
      str("channels.state", c.state_channel, "state output channel (hhr.state_t)"),
      str("process.name", c.process_name, "name in RIG_STATUS"),
      integer("process.rt_priority", c.rt_priority, "SCHED_FIFO priority (1-99) if permitted, 0 = normal"),
      str("delay.method", method, "none | nearest | replay"),
      dbl("delay.max_delay_s", f.max_delay_s, "poses captured longer ago are too old"),
      dbl("delay.late_after_s", f.late_after_s, "arrival later than this after capture counts as late"),
      dbl("delay.anchor_max_s", f.anchor_max_s, "covariance propagated at least this often without poses"),
      dbl("filter.gravity_mps2", f.gravity_mps2, "known gravity along -z of the mocap world"),
      dbl("noise.accel", f.noise.accel, "accelerometer white noise, m/s^2/sqrt(Hz)"),
      dbl("noise.gyro", f.noise.gyro, "gyro white noise, rad/s/sqrt(Hz)"),
      dbl("noise.accel_bias", f.noise.accel_bias, "accelerometer bias random walk, m/s^3/sqrt(Hz)"),
      dbl("noise.gyro_bias", f.noise.gyro_bias, "gyro bias random walk, rad/s^2/sqrt(Hz)"),
      dbl("noise.clock", f.noise.clock, "clock offset random walk, s/sqrt(s)"),
      dbl("mocap.pos_std_m", f.mocap_pos_std_m, "mocap position noise, m"),
      dbl("mocap.rot_std_rad", f.mocap_rot_std_rad, "mocap orientation noise, rad"),
      dbl("mocap.gate_chi2", f.gate_chi2, "Mahalanobis gate (chi-square, 6 dof); 0 disables"),
      vec3("mocap.marker_pos_m", f.marker.r_b, "marker-frame origin in the IMU frame, m"),
      quat("mocap.marker_quat", f.marker.q_bm, "marker frame -> IMU frame, w x y z"),
      integer("init.poses", f.init_poses, "tracked poses needed to initialise"),
      dbl("init.max_gap_s", f.init_max_gap_s, "max time between the init poses"),
      dbl("init.vel_std_mps", f.init_vel_std_mps, "initial velocity std"),
      dbl("init.accel_bias_std", f.init_accel_bias_std, "initial accelerometer bias std, m/s^2"),
      dbl("init.gyro_bias_std", f.init_gyro_bias_std, "initial gyro bias std, rad/s"),
      dbl("imu.accel_max_mps2", f.imu_accel_max_mps2, "larger |accel| components are rejected"),
      dbl("imu.gyro_max_rps", f.imu_gyro_max_rps, "larger |gyro| components are rejected"),
      dbl("imu.max_dt_s", f.imu_max_dt_s, "IMU gap that forces a reset"),
      integer("reset.after_gated", f.reset_after_gated, "consecutive gated poses that mean divergence"),
      dbl("reset.max_speed_mps", f.max_speed_mps, "faster means divergence"),
      dbl("reset.max_pos_std_m", f.max_pos_std_m, "larger position std means reset"),
      dbl("status.stale_after_s", f.stale_after_s, "MOCAP_STALE when no pose fused for this long"),
      boolean("clock.estimate", f.estimate_clock_offset, "estimate the mocap clock offset (replay only)"),
      dbl("clock.offset_init_s", f.clock_offset_init_s, "initial offset estimate, s"),
      dbl("clock.offset_std_s", f.clock_offset_std_s, "prior std of the offset, s"),
  };
}

void flatten(const toml::table& t, const std::string& prefix, std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (auto&& [k, v] : t) {
    const std::string name = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table())
      flatten(*sub, name, out);
    else
      out.emplace_back(name, &v);
  }
}

}  // namespace

std::string load_config(const std::string& path, const std::vector<std::string>& overrides, ProcessConfig& out) {
  ProcessConfig c;
  std::string method = to_string(c.filter.delay);
  std::vector<Key> ks = keys(c, method);
  std::map<std::string, Key*> by_name;
  for (Key& k : ks) by_name[k.name] = &k;

  auto apply = [&](const std::string& where, const std::string& name, const toml::node& n) -> std::string {
    auto it = by_name.find(name);
    if (it == by_name.end()) return where + ": unknown key '" + name + "'";
    const std::string e = it->second->set(n);
    return e.empty() ? "" : where + ": " + name + ": " + e;
  };

  if (!path.empty()) {
    toml::table t;
    try {
      t = toml::parse_file(path);
    } catch (const toml::parse_error& e) {
      std::ostringstream o;
      o << path << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
      return o.str();
    }
    std::vector<std::pair<std::string, const toml::node*>> leaves;
    flatten(t, "", leaves);
    for (auto& [name, node] : leaves)
      if (std::string e = apply(path, name, *node); !e.empty()) return e;
  }
  for (const std::string& ov : overrides) {
    const auto eq = ov.find('=');
    if (eq == std::string::npos || eq == 0) return "--set " + ov + ": expected key=value";
    const std::string name = ov.substr(0, eq), value = ov.substr(eq + 1);
    toml::table t;
    try {
      t = toml::parse("v = " + value);
    } catch (const toml::parse_error&) {
      t = toml::table{{"v", value}};  // a bare word: a string
    }
    if (std::string e = apply("--set", name, *t.get("v")); !e.empty()) return e;
  }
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
  std::ostringstream o;
  for (const Key& k : keys(c, method)) o << "  " << k.name << " = " << k.show() << "   # " << k.doc << "\n";
  return o.str();
}

}  // namespace hhr::eskf
