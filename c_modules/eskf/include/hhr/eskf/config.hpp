// TOML configuration of the hhr-eskf process (config/eskf.toml), with
// `--set section.key=value` overrides. Every key is known: an unknown or
// mistyped key is an error naming the file and the key.
#pragma once

#include <string>
#include <vector>

#include "hhr/eskf/filter.hpp"

namespace hhr::eskf {

struct ProcessConfig {
  Config filter;
  std::string imu_channel = "IMU";
  std::string mocap_channel = "MOCAP_ROBOT";
  std::string state_channel = "STATE_ROBOT";
  std::string process_name = "hhr-eskf";
  int rt_priority = 0;   // SCHED_FIFO priority to ask for (1-99), 0 = normal scheduling
};

// Loads `path` (empty: defaults only), then applies the overrides ("a.b=value";
// value is TOML, or a bare string). Returns "" on success, else the error.
std::string load_config(const std::string& path, const std::vector<std::string>& overrides, ProcessConfig& out);

// Every key with its current value, one "key = value" line each (for --help / docs).
std::string describe_config(const ProcessConfig& c);

}  // namespace hhr::eskf
