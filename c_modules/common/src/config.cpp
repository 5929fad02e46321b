// hhr::config: TOML files and --set overrides into a program's list of keys.
#include "hhr/config.hpp"

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <utility>

#include <toml++/toml.h>

namespace hhr::config {

namespace {

Value to_value(const toml::node& n) {
  Value v;
  if (auto b = n.value_exact<bool>()) {
    v.type = Value::Type::Boolean, v.boolean = *b;
  } else if (auto i = n.value_exact<int64_t>()) {
    v.type = Value::Type::Integer, v.integer = *i, v.number = static_cast<double>(*i);
  } else if (auto f = n.value_exact<double>()) {
    v.type = Value::Type::Float, v.number = *f;
  } else if (auto s = n.value_exact<std::string>()) {
    v.type = Value::Type::String, v.string = *s;
  } else if (const toml::array* a = n.as_array()) {
    v.type = Value::Type::Array;
    for (const toml::node& e : *a) v.items.push_back(to_value(e));
  }
  return v;
}

using Leaves = std::vector<std::pair<std::string, const toml::node*>>;

void flatten(const toml::table& t, const std::string& prefix, Leaves& out) {
  for (auto&& [k, v] : t) {
    const std::string name = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table())
      flatten(*sub, name, out);
    else
      out.emplace_back(name, &v);
  }
}

std::string section_of(const std::string& name) {
  const auto dot = name.rfind('.');
  return dot == std::string::npos ? "" : name.substr(0, dot);
}

// The known keys next to an unknown one: those of its section, else the top-level names.
std::string known_near(const std::string& name, const std::vector<Key>& keys) {
  const std::string sec = section_of(name);
  std::string list;
  if (!sec.empty())
    for (const Key& k : keys)
      if (section_of(k.name) == sec) list += (list.empty() ? "" : ", ") + k.name.substr(sec.size() + 1);
  if (!list.empty()) return "known in [" + sec + "]: " + list;
  std::set<std::string> top;
  for (const Key& k : keys) top.insert(k.name.substr(0, k.name.find('.')));
  for (const std::string& t : top) list += (list.empty() ? "" : ", ") + t;
  return "known: " + list;
}

// Parses a file; "" or "file:line:col: what" (or that it cannot be read).
std::string parse(const std::string& path, toml::table& t) {
  if (!std::ifstream(path).good()) return path + ": no such config file (or not readable)";
  try {
    t = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream o;
    o << path << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    return o.str();
  }
  return "";
}

}  // namespace

std::string show_number(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

std::string read_numbers(const Value& v, double* dst, int n) {
  const std::string want = "expected a list of " + std::to_string(n) + " numbers";
  if (v.type != Value::Type::Array || static_cast<int>(v.items.size()) != n) return want;
  for (int i = 0; i < n; ++i) {
    if (!v.items[i].is_number()) return want;
    if (!std::isfinite(v.items[i].number)) return "expected finite numbers";
  }
  for (int i = 0; i < n; ++i) dst[i] = v.items[i].number;
  return "";
}

Key number(const std::string& name, double& dst, const std::string& doc, double scale) {
  return {name, doc,
          [&dst, scale](const Value& v) -> std::string {
            if (!v.is_number()) return "expected a number";
            if (!std::isfinite(v.number)) return "expected a finite number";
            dst = v.number * scale;
            return "";
          },
          [&dst, scale] { return show_number(dst / scale); }};
}

Key integer(const std::string& name, int& dst, const std::string& doc) {
  return {name, doc,
          [&dst](const Value& v) -> std::string {
            if (v.type != Value::Type::Integer) return "expected an integer";
            if (v.integer < INT32_MIN || v.integer > INT32_MAX) return "integer out of range";
            dst = static_cast<int>(v.integer);
            return "";
          },
          [&dst] { return std::to_string(dst); }};
}

Key boolean(const std::string& name, bool& dst, const std::string& doc) {
  return {name, doc,
          [&dst](const Value& v) -> std::string {
            if (v.type != Value::Type::Boolean) return "expected true or false";
            dst = v.boolean;
            return "";
          },
          [&dst] { return std::string(dst ? "true" : "false"); }};
}

Key string(const std::string& name, std::string& dst, const std::string& doc) {
  return {name, doc,
          [&dst](const Value& v) -> std::string {
            if (v.type != Value::Type::String) return "expected a string";
            if (v.string.empty()) return "must not be empty";
            dst = v.string;
            return "";
          },
          [&dst] { return "\"" + dst + "\""; }};
}

Key numbers(const std::string& name, double* dst, int n, const std::string& doc) {
  return {name, doc, [dst, n](const Value& v) { return read_numbers(v, dst, n); },
          [dst, n] {
            std::string s = "[";
            for (int i = 0; i < n; ++i) s += (i ? ", " : "") + show_number(dst[i]);
            return s + "]";
          }};
}

Key custom(const std::string& name, const std::string& doc, Setter set, std::function<std::string()> show) {
  return {name, doc, std::move(set), std::move(show)};
}

std::string error(const std::string& where, const std::string& key, const std::string& why) {
  return (where.empty() ? std::string("config") : where) + ": " + key + ": " + why;
}

std::string load(const std::string& path, const std::vector<std::string>& overrides, const std::vector<Key>& keys,
                 std::set<std::string>* given) {
  std::map<std::string, const Key*> by_name;
  for (const Key& k : keys) by_name[k.name] = &k;
  auto apply = [&](const std::string& where, const std::string& name, const toml::node& n) -> std::string {
    auto it = by_name.find(name);
    if (it == by_name.end()) return error(where, name, "unknown key (" + known_near(name, keys) + ")");
    if (std::string e = it->second->set(to_value(n)); !e.empty()) return error(where, name, e);
    if (given) given->insert(name);
    return "";
  };

  if (!path.empty()) {
    toml::table t;
    if (std::string e = parse(path, t); !e.empty()) return e;
    Leaves leaves;
    flatten(t, "", leaves);
    for (auto& [name, node] : leaves)
      if (std::string e = apply(path, name, *node); !e.empty()) return e;
  }
  for (const std::string& ov : overrides) {
    const auto eq = ov.find('=');
    if (eq == std::string::npos || eq == 0) return "--set " + ov + ": expected key=value";
    const std::string name = ov.substr(0, eq), raw = ov.substr(eq + 1);
    toml::table t;
    try {
      t = toml::parse("v = " + raw);
    } catch (const toml::parse_error&) {
      t = toml::table{{"v", raw}};  // a bare word: a string
    }
    const toml::node& v = *t.get("v");
    if (const toml::table* sub = v.as_table()) {  // --set mount={rpy_deg=[0, 0, 90]}
      Leaves leaves;
      flatten(*sub, name, leaves);
      for (auto& [n, node] : leaves)
        if (std::string e = apply("--set", n, *node); !e.empty()) return e;
    } else if (std::string e = apply("--set", name, v); !e.empty()) {
      return e;
    }
  }
  return "";
}

std::string peek_string(const std::string& path, const std::string& key, std::string& out) {
  toml::table t;
  if (std::string e = parse(path, t); !e.empty()) return e;
  const toml::node* n = t.at_path(key).node();
  if (!n) return error(path, key, "missing");
  auto s = n->value_exact<std::string>();
  if (!s || s->empty()) return error(path, key, "expected a non-empty string");
  out = *s;
  return "";
}

std::string describe(const std::vector<Key>& keys) {
  std::ostringstream o;
  for (const Key& k : keys) o << "  " << k.name << " = " << k.show() << "   # " << k.doc << "\n";
  return o.str();
}

}  // namespace hhr::config
