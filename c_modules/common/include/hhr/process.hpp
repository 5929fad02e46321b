// Glue shared by the thin LCM mains of c_modules: the bus URL, a stop flag set
// by SIGINT/SIGTERM, and the RIG_STATUS reporter. Libraries never include this.
#pragma once

#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <set>
#include <string>
#include <unistd.h>

#include <lcm/lcm-cpp.hpp>

#include "hhr/process_status_t.hpp"

namespace hhr {

// The LCM URL: the command line's, else $LCM_DEFAULT_URL, else LCM's default
// group with TTL 0 (the same default as hhr.bus.DEFAULT_URL).
inline std::string lcm_url(const std::string& from_cli) {
  if (!from_cli.empty()) return from_cli;
  if (const char* env = std::getenv("LCM_DEFAULT_URL")) return env;
  // TTL 0: stays on this host; 4 MiB receive buffer: rides out a busy scheduler at 1 kHz.
  return "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";
}

// LCM queues 30 messages per subscription by default: 30 ms at the 1 kHz IMU
// rate, less than a loaded machine can deschedule a process for, and what is
// dropped there is gone without a trace. Every hhr subscription gets a deep
// queue instead (the same depth as hhr.bus.SUBSCRIPTION_QUEUE).
constexpr int kSubscriptionQueue = 10000;
inline lcm::Subscription* deep_queue(lcm::Subscription* sub) {
  if (sub) sub->setQueueCapacity(kSubscriptionQueue);
  return sub;
}

// The channels this process subscribed to. Every StatusReporter reports them
// as "sub:<channel>" counters in RIG_STATUS (as hhr.bus does), so a rig can be
// checked for who reads what: no TRUTH_* reader but the declared scorers
// (py_modules/hhr/truth.py).
inline std::set<std::string>& subscriptions() {
  static std::set<std::string> channels;
  return channels;
}
// deep_queue() for a subscription to `channel`, recorded in subscriptions().
inline lcm::Subscription* deep_queue(lcm::Subscription* sub, const std::string& channel) {
  if (sub) subscriptions().insert(channel);
  return deep_queue(sub);
}

// Set by SIGINT/SIGTERM so the main loop can exit cleanly.
inline volatile std::sig_atomic_t& stop_requested() {
  static volatile std::sig_atomic_t flag = 0;
  return flag;
}
inline void install_stop_handlers() {
  auto handler = [](int) { stop_requested() = 1; };
  std::signal(SIGINT, handler);
  std::signal(SIGTERM, handler);
}

// Publishes process_status_t on RIG_STATUS once per period of *bus* time
// (the time of the messages the process consumes).
class StatusReporter {
 public:
  StatusReporter(lcm::LCM& lcm, std::string process, int64_t period_us = 1000000)
      : lcm_(lcm), process_(std::move(process)), period_us_(period_us) {
    if (const char* rig = std::getenv("HHR_RIG")) rig_ = rig;
    // Under the rig runner, report under the command id so `hhr rig status`
    // joins the runner's view of the process with the process's own counters.
    if (const char* id = std::getenv("HHR_PROCESS")) process_ = id;
    char host[256] = {0};
    gethostname(host, sizeof(host) - 1);
    host_ = host;
  }
  void count(const std::string& name, int64_t n = 1) { counters_[name] += n; }
  void set(const std::string& name, int64_t value) { counters_[name] = value; }
  void message(std::string m) { message_ = std::move(m); }

  // Publishes when a period has passed since the last report; returns true if it did.
  bool maybe_publish(int64_t now_us) {
    if (next_us_ != INT64_MIN && now_us < next_us_) return false;
    if (start_us_ == INT64_MIN) start_us_ = now_us;
    next_us_ = now_us + period_us_;
    publish(now_us);
    return true;
  }

  void publish(int64_t now_us) {
    process_status_t m{};
    m.utime = now_us;
    m.rig = rig_;
    m.process = process_;
    m.host = host_;
    m.reporter = process_;
    m.state = process_status_t::STATE_RUNNING;
    m.pid = static_cast<int32_t>(getpid());
    m.uptime_s = start_us_ == INT64_MIN ? 0.0 : (now_us - start_us_) * 1e-6;
    m.message = message_;
    for (const auto& [k, v] : counters_) {
      m.counter_name.push_back(k);
      m.counter_value.push_back(v);
    }
    for (const auto& ch : subscriptions()) {
      m.counter_name.push_back("sub:" + ch);
      m.counter_value.push_back(1);
    }
    m.n_counters = static_cast<int32_t>(m.counter_name.size());
    lcm_.publish("RIG_STATUS", &m);
  }

 private:
  lcm::LCM& lcm_;
  std::string process_, rig_, host_, message_;
  int64_t period_us_;
  int64_t next_us_ = INT64_MIN;
  int64_t start_us_ = INT64_MIN;
  std::map<std::string, int64_t> counters_;
};

}  // namespace hhr
