// The one checked-TOML reader of c_modules (toml++, Debian's libtomlplusplus-dev).
//
// A program lists its keys once: name ("section.key", the unit in the name),
// a one-line doc, where the value goes. load() reads the file, then the
// `--set key=value` overrides, into those keys and rejects the rest:
//
//   file:line:col: <toml++'s description>                  (a syntax error)
//   file: delta.forearm_mm: unknown key (known in [delta]: base_side_m, ...)
//   --set: noise.accel: expected a number                  (a wrong type)
//
// Checks that need more than one key (a > b, derived values) stay with the
// program, after load(), reported with error(). toml++ stays inside
// src/config.cpp: a setter sees a Value, so users need no TOML headers.
#pragma once

#include <cstdint>
#include <functional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace hhr::config {

// A TOML value handed to a key's setter (tables never reach a setter: they
// are flattened into dotted names).
struct Value {
  enum class Type { Boolean, Integer, Float, String, Array, Other };
  Type type = Type::Other;
  bool boolean = false;
  int64_t integer = 0;
  double number = 0;  // Integer and Float
  std::string string;
  std::vector<Value> items;  // Array
  bool is_number() const { return type == Type::Integer || type == Type::Float; }
};

// Sets the destination from a Value; returns "" or what is wrong ("expected a number").
using Setter = std::function<std::string(const Value&)>;

struct Key {
  std::string name;  // "section.key"
  std::string doc;   // one line, with the unit
  Setter set;
  std::function<std::string()> show;  // the current value as TOML
};

// The common key kinds. Numbers must be finite; `scale` converts the file's
// unit to the stored one (a "_deg" key stored in radians: scale = pi / 180).
Key number(const std::string& name, double& dst, const std::string& doc, double scale = 1.0);
Key integer(const std::string& name, int& dst, const std::string& doc);
Key boolean(const std::string& name, bool& dst, const std::string& doc);
Key string(const std::string& name, std::string& dst, const std::string& doc);  // non-empty
Key numbers(const std::string& name, double* dst, int n, const std::string& doc);  // a list of n numbers
Key custom(const std::string& name, const std::string& doc, Setter set, std::function<std::string()> show);

// Reads a list of n finite numbers; "" or what is wrong.
std::string read_numbers(const Value& v, double* dst, int n);
// A number as --print-config shows it.
std::string show_number(double v);

// Loads `path` (empty: no file, defaults only), then `overrides` ("a.b=value":
// value is TOML, else a bare word is a string). Returns "" or the first error,
// naming the file (or "--set") and the key. `given`, if set, receives the
// names of the keys the file or an override set.
std::string load(const std::string& path, const std::vector<std::string>& overrides, const std::vector<Key>& keys,
                 std::set<std::string>* given = nullptr);

// Reads one string key of a file and nothing else (e.g. which robot a file
// describes, before its keys are known); "" or the error.
std::string peek_string(const std::string& path, const std::string& key, std::string& out);

// "where: key: why" (where: the file, or "config" without one).
std::string error(const std::string& where, const std::string& key, const std::string& why);

// Every key, "  name = value   # doc" per line (--print-config, the README).
std::string describe(const std::vector<Key>& keys);

// Thrown by readers that prefer exceptions; what() is load()'s message.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace hhr::config
