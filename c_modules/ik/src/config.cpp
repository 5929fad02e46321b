#include "hhr/ik/config.hpp"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <toml++/toml.h>

namespace hhr::ik {

namespace {

constexpr double kDeg = M_PI / 180.0;

// Reads one table, remembering the keys it used so the rest can be rejected.
class Table {
 public:
  Table(const toml::table* t, std::string where) : t_(t), where_(std::move(where)) {}
  ~Table() = default;

  double number(const std::string& key, double def, bool required = false) {
    used_.insert(key);
    const toml::node* n = t_ ? t_->get(key) : nullptr;
    if (!n) {
      if (required) fail(key, "missing required key");
      return def;
    }
    double v;
    if (auto i = n->value_exact<int64_t>()) v = static_cast<double>(*i);
    else if (auto f = n->value_exact<double>()) v = *f;
    else fail(key, "expected a number");
    if (!std::isfinite(v)) fail(key, "expected a finite number");
    return v;
  }
  bool boolean(const std::string& key, bool def) {
    used_.insert(key);
    const toml::node* n = t_ ? t_->get(key) : nullptr;
    if (!n) return def;
    auto b = n->value_exact<bool>();
    if (!b) fail(key, "expected true or false");
    return *b;
  }
  std::string string(const std::string& key, const std::string& def) {
    used_.insert(key);
    const toml::node* n = t_ ? t_->get(key) : nullptr;
    if (!n) return def;
    auto s = n->value_exact<std::string>();
    if (!s || s->empty()) fail(key, "expected a non-empty string");
    return *s;
  }
  Eigen::Vector3d vec3(const std::string& key, const Eigen::Vector3d& def) {
    used_.insert(key);
    const toml::node* n = t_ ? t_->get(key) : nullptr;
    if (!n) return def;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) fail(key, "expected a list of 3 numbers");
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) {
      const toml::node& e = *a->get(i);
      if (auto x = e.value_exact<int64_t>()) v[i] = static_cast<double>(*x);
      else if (auto y = e.value_exact<double>()) v[i] = *y;
      else fail(key, "expected a list of 3 numbers");
      if (!std::isfinite(v[i])) fail(key, "expected finite numbers");
    }
    return v;
  }
  // Every key of the table must have been read.
  void done() const {
    if (!t_) return;
    for (const auto& [k, v] : *t_) {
      if (!used_.count(std::string(k.str()))) {
        std::string known;
        for (const auto& u : used_) known += (known.empty() ? "" : ", ") + u;
        fail(std::string(k.str()), "unknown key (known: " + known + ")");
      }
    }
  }
  [[noreturn]] void fail(const std::string& key, const std::string& why) const {
    throw ConfigError(where_ + "." + key + ": " + why);
  }
  void check(bool ok, const std::string& key, const std::string& why) const {
    if (!ok) fail(key, why);
  }

 private:
  const toml::table* t_;
  std::string where_;
  std::set<std::string> used_;
};

toml::table parse(const std::string& path, const std::vector<std::string>& overrides) {
  toml::table root;
  if (!std::ifstream(path).good()) throw ConfigError(path + ": no such config file (or not readable)");
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << path << ": " << e.description() << " (line " << e.source().begin.line << ")";
    throw ConfigError(os.str());
  }
  for (const std::string& ov : overrides) {
    const auto eq = ov.find('=');
    if (eq == std::string::npos) throw ConfigError("override '" + ov + "': expected key=value");
    std::string key = ov.substr(0, eq), raw = ov.substr(eq + 1);
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + raw);
    } catch (const toml::parse_error&) {
      parsed = toml::table{{"v", raw}};
    }
    std::vector<std::string> parts;
    std::stringstream ss(key);
    for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);
    if (parts.empty() || parts.back().empty()) throw ConfigError("override '" + ov + "': empty key");
    toml::table* t = &root;
    for (size_t i = 0; i + 1 < parts.size(); ++i) {
      toml::node* n = t->get(parts[i]);
      if (!n) {
        t->insert(parts[i], toml::table{});
        n = t->get(parts[i]);
      }
      t = n->as_table();
      if (!t) throw ConfigError("override '" + ov + "': " + parts[i] + " is not a table");
    }
    t->insert_or_assign(parts.back(), *parsed.get("v"));
  }
  return root;
}

const toml::table* sub(const toml::table& root, const std::string& path, const std::string& name) {
  const toml::node* n = root.get(name);
  if (!n) return nullptr;
  const toml::table* t = n->as_table();
  if (!t) throw ConfigError(path + "." + name + ": expected a table");
  return t;
}

Eigen::Isometry3d read_pose(Table& t) {
  const Eigen::Vector3d tr = t.vec3("translation_m", Eigen::Vector3d::Zero());
  const Eigen::Vector3d rpy = t.vec3("rpy_deg", Eigen::Vector3d::Zero()) * kDeg;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rpy_to_matrix(rpy[0], rpy[1], rpy[2]);
  T.translation() = tr;
  return T;
}

ProcessConfig read_process(const toml::table& root, const std::string& path) {
  Table t(sub(root, path, "process"), path + ": process");
  ProcessConfig p;
  p.state_channel = t.string("state_channel", p.state_channel);
  p.target_channel = t.string("target_channel", p.target_channel);
  p.cmd_channel = t.string("cmd_channel", p.cmd_channel);
  p.max_pos_std_m = t.number("max_pos_std_m", p.max_pos_std_m);
  t.check(p.max_pos_std_m > 0, "max_pos_std_m", "must be > 0");
  p.hold_on_mocap_stale = t.boolean("hold_on_mocap_stale", p.hold_on_mocap_stale);
  p.target_timeout_s = t.number("target_timeout_s", p.target_timeout_s);
  t.check(p.target_timeout_s >= 0, "target_timeout_s", "must be >= 0");
  const double rt = t.number("rt_priority", p.rt_priority);
  t.check(rt == static_cast<int>(rt) && rt >= 0 && rt <= 99, "rt_priority", "must be an integer 0..99");
  p.rt_priority = static_cast<int>(rt);
  t.done();
  return p;
}

void check_top(const toml::table& root, const std::string& path, const std::string& kind,
               std::initializer_list<const char*> sections) {
  std::set<std::string> known(sections.begin(), sections.end());
  known.insert("robot");
  for (const auto& [k, v] : root)
    if (!known.count(std::string(k.str()))) throw ConfigError(path + ": unknown section or key '" + std::string(k.str()) + "'");
  auto r = root["robot"].value<std::string>();
  if (!r) throw ConfigError(path + ".robot: missing (expected \"" + kind + "\")");
  if (*r != kind) throw ConfigError(path + ".robot: is \"" + *r + "\", expected \"" + kind + "\"");
}

}  // namespace

Eigen::Matrix3d rpy_to_matrix(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

std::string robot_kind(const std::string& path) {
  toml::table root = parse(path, {});
  auto r = root["robot"].value<std::string>();
  if (!r) throw ConfigError(path + ".robot: missing (expected \"five_axis\" or \"single_axis\")");
  return *r;
}

FiveAxisFile load_five_axis(const std::string& path, const std::vector<std::string>& overrides) {
  const toml::table root = parse(path, overrides);
  check_top(root, path, "five_axis", {"mount", "delta", "tool", "workspace", "motor", "process"});
  FiveAxisFile f;
  {
    Table t(sub(root, path, "mount"), path + ": mount");
    f.kin.T_body_delta = read_pose(t);
    t.done();
  }
  {
    Table t(sub(root, path, "delta"), path + ": delta");
    DeltaGeometry& g = f.kin.delta;
    g.base_side_m = t.number("base_side_m", g.base_side_m);
    g.effector_side_m = t.number("effector_side_m", g.effector_side_m);
    g.upper_arm_m = t.number("upper_arm_m", g.upper_arm_m);
    g.forearm_m = t.number("forearm_m", g.forearm_m);
    g.alpha_min_rad = t.number("alpha_min_deg", g.alpha_min_rad / kDeg) * kDeg;
    g.alpha_max_rad = t.number("alpha_max_deg", g.alpha_max_rad / kDeg) * kDeg;
    g.parallelogram_min_rad = t.number("parallelogram_min_deg", g.parallelogram_min_rad / kDeg) * kDeg;
    g.min_conditioning = t.number("min_conditioning", g.min_conditioning);
    t.check(g.base_side_m > 0, "base_side_m", "must be > 0");
    t.check(g.effector_side_m > 0, "effector_side_m", "must be > 0");
    t.check(g.upper_arm_m > 0, "upper_arm_m", "must be > 0");
    t.check(g.forearm_m > 0, "forearm_m", "must be > 0");
    t.check(g.alpha_min_rad < g.alpha_max_rad, "alpha_max_deg", "must exceed alpha_min_deg");
    t.check(g.parallelogram_min_rad >= 0 && g.parallelogram_min_rad < M_PI / 2, "parallelogram_min_deg",
            "must be in [0, 90)");
    t.check(g.min_conditioning >= 0 && g.min_conditioning < 1, "min_conditioning", "must be in [0, 1)");
    t.done();
  }
  {
    Table t(sub(root, path, "tool"), path + ": tool");
    ToolGeometry& g = f.kin.tool;
    g.platform_to_pitch_m = t.vec3("platform_to_pitch_m", g.platform_to_pitch_m);
    g.pitch_to_yaw_m = t.vec3("pitch_to_yaw_m", g.pitch_to_yaw_m);
    g.yaw_to_tip_m = t.vec3("yaw_to_tip_m", g.yaw_to_tip_m);
    g.pitch_min_rad = t.number("pitch_min_deg", g.pitch_min_rad / kDeg) * kDeg;
    g.pitch_max_rad = t.number("pitch_max_deg", g.pitch_max_rad / kDeg) * kDeg;
    g.yaw_min_rad = t.number("yaw_min_deg", g.yaw_min_rad / kDeg) * kDeg;
    g.yaw_max_rad = t.number("yaw_max_deg", g.yaw_max_rad / kDeg) * kDeg;
    t.check(g.pitch_min_rad <= g.pitch_max_rad && g.pitch_min_rad > -M_PI && g.pitch_max_rad < M_PI, "pitch_max_deg",
            "need -180 < pitch_min_deg <= pitch_max_deg < 180");
    t.check(g.yaw_min_rad <= g.yaw_max_rad && g.yaw_min_rad > -M_PI / 2 && g.yaw_max_rad < M_PI / 2, "yaw_max_deg",
            "need -90 < yaw_min_deg <= yaw_max_deg < 90 (yaw = +-90 is the chain's singularity)");
    t.done();
  }
  {
    Table t(sub(root, path, "workspace"), path + ": workspace");
    f.kin.sphere.centre_m = t.vec3("centre_m", f.kin.sphere.centre_m);
    f.kin.sphere.radius_m = t.number("radius_m", f.kin.sphere.radius_m);
    t.done();
    double alpha[3], cond;
    DeltaKinematics dk(f.kin.delta);
    const DeltaStatus st = dk.inverse(f.kin.sphere.centre_m, alpha, &cond);
    t.check(st == DeltaStatus::kOk, "centre_m",
            std::string("the workspace centre must be reachable by the delta (it is: ") + to_string(st) + ")");
  }
  {
    Table t(sub(root, path, "motor"), path + ": motor");
    MotorConfig& m = f.motor;
    m.counts_per_rev = t.number("counts_per_rev", m.counts_per_rev);
    const double arm = t.number("belt_teeth_arm", 89), mot = t.number("belt_teeth_motor", 24);
    t.check(m.counts_per_rev > 0, "counts_per_rev", "must be > 0");
    t.check(arm > 0 && mot > 0, "belt_teeth_arm", "tooth counts must be > 0");
    m.reduction = arm / mot;
    const Eigen::Vector3d z = t.vec3("zero_counts", Eigen::Vector3d::Zero());
    const Eigen::Vector3d d = t.vec3("direction", Eigen::Vector3d::Ones());
    for (int i = 0; i < 3; ++i) {
      m.zero_counts[i] = z[i];
      t.check(d[i] == 1.0 || d[i] == -1.0, "direction", "each entry must be 1 or -1");
      m.direction[i] = d[i];
    }
    t.done();
  }
  f.process = read_process(root, path);
  return f;
}

SingleAxisFile load_single_axis(const std::string& path, const std::vector<std::string>& overrides) {
  const toml::table root = parse(path, overrides);
  check_top(root, path, "single_axis", {"nozzle", "gantry", "process"});
  SingleAxisFile f;
  {
    Table t(sub(root, path, "nozzle"), path + ": nozzle");
    f.kin.T_body_nozzle = read_pose(t);
    t.done();
  }
  {
    Table t(sub(root, path, "gantry"), path + ": gantry");
    f.kin.stroke_m = t.number("stroke_m", f.kin.stroke_m);
    f.kin.on_line_tol_m = t.number("on_line_tol_m", f.kin.on_line_tol_m);
    t.check(f.kin.stroke_m > 0, "stroke_m", "must be > 0");
    t.check(f.kin.on_line_tol_m >= 0, "on_line_tol_m", "must be >= 0");
    t.done();
  }
  f.process = read_process(root, path);
  return f;
}

}  // namespace hhr::ik
