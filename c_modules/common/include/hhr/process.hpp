// Glue shared by the thin LCM mains of c_modules: the bus URL, a stop flag set
// by SIGINT/SIGTERM, and the RIG_STATUS reporter. Libraries never include this.
#pragma once

#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <unistd.h>
#include <cstdio>
#include <functional>
#include <memory>
#include <vector>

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

// --- the thin main: command line, exit codes, opening and running the bus ---
// Exit codes of every main (the same as the Python processes'): 0 done,
// 1 the bus failed (cannot open, LCM error), 2 bad usage or configuration.
constexpr int kExitOk = 0, kExitBusError = 1, kExitConfigError = 2;
// parse_common_args: go on with the program.
constexpr int kContinue = -1;

// The options every main takes: --config FILE, --set key=value (repeatable),
// --lcm-url URL, --help/-h (prints `usage`).
struct CommonArgs {
  std::string config_path, lcm_url;
  std::vector<std::string> overrides;
};

// A program's own option: returns true if it takes `arg`, calling value() for
// its argument; sets `error` (and returns true) for a bad argument.
using ExtraOption =
    std::function<bool(const std::string& arg, const std::function<std::string()>& value, std::string& error)>;

// Says "program: why" on stderr and returns kExitConfigError (usage and configuration errors).
inline int config_error(const char* program, const std::string& why) {
  std::fprintf(stderr, "%s: %s\n", program, why.c_str());
  return kExitConfigError;
}

// Parses the command line. Returns kContinue, or the exit code: kExitOk after
// --help, kExitConfigError on a missing value or an unknown argument.
inline int parse_common_args(const char* program, const char* usage, int argc, char** argv, CommonArgs& out,
                             const ExtraOption& extra = {}) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    bool missing = false;
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) return missing = true, std::string();
      return argv[++i];
    };
    std::string error;
    bool taken = true;
    if (a == "--help" || a == "-h") {
      std::fputs(usage, stdout);
      return kExitOk;
    } else if (a == "--config") {
      out.config_path = value();
    } else if (a == "--set") {
      out.overrides.push_back(value());
    } else if (a == "--lcm-url") {
      out.lcm_url = value();
    } else {
      taken = extra && extra(a, value, error);
    }
    if (missing) return config_error(program, a + " needs a value (see --help)");
    if (!taken) return config_error(program, "unknown argument '" + a + "' (see --help)");
    if (!error.empty()) return config_error(program, error);
  }
  return kContinue;
}

// Opens the bus (hhr::lcm_url) and installs the stop handlers; on failure says
// so on stderr and returns nullptr (exit with kExitBusError).
inline std::unique_ptr<lcm::LCM> open_bus(const char* program, const std::string& url_from_cli) {
  const std::string url = lcm_url(url_from_cli);
  auto lcm = std::make_unique<lcm::LCM>(url);
  if (!lcm->good()) {
    std::fprintf(stderr, "%s: cannot open LCM bus %s\n", program, url.c_str());
    return nullptr;
  }
  install_stop_handlers();
  return lcm;
}

// Handles messages until SIGINT/SIGTERM; returns the exit code (kExitBusError on an LCM error).
inline int run_until_stopped(const char* program, lcm::LCM& lcm) {
  while (!stop_requested()) {
    if (lcm.handleTimeout(100) < 0 && !stop_requested()) {
      std::fprintf(stderr, "%s: LCM error, exiting\n", program);
      return kExitBusError;
    }
  }
  return kExitOk;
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
    next_us_ = now_us + period_us_;
    publish(now_us);
    return true;
  }

  // uptime_s: bus time since the first report (the runner reports wall time for
  // the processes it started; hhr.bus.StatusReporter means the same).
  void publish(int64_t now_us) {
    if (start_us_ == INT64_MIN) start_us_ = now_us;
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

// Messages lost on one channel, from its sequence number (+1 per message):
// the same rules as hhr.bus.SeqGaps (a step back is a publisher restart).
struct SeqGaps {
  bool seen = false;
  int64_t first = 0, last = 0, missed = 0, restarts = 0;
  void add(int64_t seq) {
    if (!seen) {
      seen = true, first = last = seq;
      return;
    }
    if (seq == last) return;
    if (seq < last) {
      ++restarts, last = seq;
      return;
    }
    missed += seq - last - 1;
    last = seq;
  }
};

// Real-time priority for the 1 kHz path (hhr-eskf, hhr-ik): on a loaded
// machine the IMU -> STATE_ROBOT -> JOINT_CMD chain waits behind every other
// runnable process (p99 1.3 ms at load 8, ~120 us with SCHED_FIFO). Asked for
// by the process itself (`process.rt_priority` / --rt-priority), so every
// launcher (procman, the rig runner, a shell) gets the same; where the machine
// refuses, the process runs normally and says so in RIG_STATUS.
struct RealTime {
  int asked = 0;          // priority asked for, 0 = none
  int priority = 0;       // SCHED_FIFO priority in effect, 0 = normal scheduling
  bool memory_locked = false;
  std::string refused;    // why not, "" if granted or not asked
};

inline RealTime request_realtime(int priority, const char* program) {
  RealTime r;
  r.asked = priority;
  if (priority <= 0) return r;
  sched_param sp{};
  sp.sched_priority = priority;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
    r.refused = "SCHED_FIFO " + std::to_string(priority) + " refused (" + std::strerror(errno) +
                "): running at normal priority; grant CAP_SYS_NICE or an rtprio limit (c_modules/eskf/README.md, real-time priority)";
    std::fprintf(stderr, "%s: %s\n", program, r.refused.c_str());
    return r;
  }
  r.priority = priority;
  // No page faults on the 1 kHz path; not fatal when the memlock limit says no.
  r.memory_locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  std::fprintf(stderr, "%s: SCHED_FIFO priority %d%s\n", program, priority,
               r.memory_locked ? ", memory locked" : " (memory not locked: memlock limit)");
  return r;
}

// rt_priority (0: normal scheduling) and rt_memory_locked in every report; the
// reason in the message when it was asked for and refused.
inline void report_realtime(StatusReporter& status, const RealTime& r) {
  status.set("rt_priority", r.priority);
  status.set("rt_memory_locked", r.memory_locked ? 1 : 0);
  if (!r.refused.empty()) status.message("real-time priority " + r.refused);
}

}  // namespace hhr
