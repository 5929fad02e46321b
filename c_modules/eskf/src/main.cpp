// hhr-eskf: the thin LCM process around hhr::eskf::Filter.
//   IMU (hhr.imu_t)           -> Filter::add_imu -> STATE_ROBOT (hhr.state2_t), every accepted sample
//   MOCAP_ROBOT (rigid_body_t)-> Filter::add_mocap
//   RIG_STATUS once per second of bus time (the IMU sample time) with the counters.
// --replay LOG --trace CSV feeds a recorded log's IMU and mocap events, in log order, through
// the same handlers with no bus and writes every Nth state: the committed reference trace
// (tests/c_modules/eskf/change_indication/) shows any change of the filter's behaviour as a diff.
// Malformed payloads are counted and reported, never thrown through LCM's C callback.
#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "hhr/eskf/config.hpp"
#include "hhr/eskf/filter.hpp"
#include "hhr/imu_t.hpp"
#include "hhr/latency.hpp"
#include "hhr/process.hpp"
#include "hhr/rigid_body_t.hpp"
#include "hhr/state2_t.hpp"

using namespace hhr::eskf;

namespace {

const char* kUsage =
    "usage: hhr-eskf [--config FILE] [--set key=value ...] [--lcm-url URL] [--print-config]\n"
    "\n"
    "Error-state Kalman filter: fuses the 1 kHz IMU with late motion capture and publishes\n"
    "the robot's state for every IMU sample. Time is taken from the messages.\n"
    "\n"
    "  --config FILE     TOML configuration (e.g. config/eskf.toml); without it, defaults\n"
    "  --set key=value   override one key, e.g. --set delay.method=nearest (repeatable)\n"
    "  --lcm-url URL     LCM URL (default: $LCM_DEFAULT_URL, else udpm loopback)\n"
    "  --print-config    print every key with its value and exit\n"
    "  --rt-priority N   run SCHED_FIFO at priority N (1-99) with memory locked, if permitted\n"
    "                    (overrides process.rt_priority; 0 = normal; RIG_STATUS rt_priority says what it got)\n"
    "  --replay LOG      no bus: feed LOG's IMU and mocap events (in log order) through the filter\n"
    "  --trace CSV       with --replay: write every Nth state and the final counters to CSV\n"
    "  --trace-every N   states between trace rows (default 50: 20 ms at 1 kHz)\n"
    "\n"
    "Channels (configurable): IMU in, MOCAP_ROBOT in, STATE_ROBOT out, RIG_STATUS out (1 Hz).\n";

struct App {
  ProcessConfig cfg;
  lcm::LCM& lcm;
  Filter filter;
  hhr::StatusReporter status;
  hhr::LatencyTracker latency;
  int64_t imu_malformed = 0, mocap_malformed = 0, state_out = 0;
  std::string last_error;
  std::string rt_note;   // why real-time priority was refused, "" if granted or not asked
  hhr::state2_t out{};
  std::FILE* trace = nullptr;   // --replay: every trace_every-th state goes here
  int64_t trace_every = 50;

  App(const ProcessConfig& c, lcm::LCM& l) : cfg(c), lcm(l), filter(c.filter), status(l, c.process_name) {}

  void on_imu(const lcm::ReceiveBuffer* rbuf, const std::string& chan) {
    const auto t_in = std::chrono::steady_clock::now();
    hhr::imu_t m;
    if (m.decode(rbuf->data, 0, rbuf->data_size) != static_cast<int>(rbuf->data_size)) {
      if (++imu_malformed == 1) std::fprintf(stderr, "hhr-eskf: malformed imu_t on %s (counting further ones)\n", chan.c_str());
      last_error = "malformed imu_t on " + chan;
      return;
    }
    ImuSample s;
    s.t_us = m.utime;
    s.accel = Vec3(m.accel[0], m.accel[1], m.accel[2]);
    s.gyro = Vec3(m.gyro[0], m.gyro[1], m.gyro[2]);
    s.seq = m.seq;
    const ImuResult r = filter.add_imu(s);
    if (r == ImuResult::Bad || r == ImuResult::OutOfRange || r == ImuResult::OutOfOrder) {
      last_error = r == ImuResult::Bad ? "IMU sample with NaN/inf rejected"
                   : r == ImuResult::OutOfRange ? "IMU sample out of range rejected"
                                                : "IMU sample out of order rejected";
      return;
    }
    publish_state();
    latency.add_us(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_in).count());
    report(m.utime);
  }

  void on_mocap(const lcm::ReceiveBuffer* rbuf, const std::string& chan) {
    hhr::rigid_body_t m;
    if (m.decode(rbuf->data, 0, rbuf->data_size) != static_cast<int>(rbuf->data_size)) {
      if (++mocap_malformed == 1)
        std::fprintf(stderr, "hhr-eskf: malformed rigid_body_t on %s (counting further ones)\n", chan.c_str());
      last_error = "malformed rigid_body_t on " + chan;
      return;
    }
    MocapSample s;
    s.stamp_us = m.utime;
    s.recv_us = m.utime_recv;
    s.pos = Vec3(m.pos[0], m.pos[1], m.pos[2]);
    s.quat = Quat(m.quat[0], m.quat[1], m.quat[2], m.quat[3]);
    s.tracked = m.tracked;
    const MocapResult r = filter.add_mocap(s);
    if (r == MocapResult::Bad) last_error = "mocap pose with NaN/inf or non-unit quaternion rejected";
    if (r == MocapResult::Reset) last_error = "filter diverged (gated poses): reset";
  }

  void publish_state() {
    const Output o = filter.output();
    out.utime = o.t_us;
    for (int i = 0; i < 3; ++i) {
      out.pos[i] = o.x.p[i];
      out.vel[i] = o.x.v[i];
      out.ang_vel[i] = o.ang_vel[i];
      out.accel_bias[i] = o.x.ab[i];
      out.gyro_bias[i] = o.x.bg[i];
      out.pos_std[i] = o.pos_std[i];
      out.rot_std[i] = o.rot_std[i];
    }
    out.quat[0] = o.x.q.w();
    out.quat[1] = o.x.q.x();
    out.quat[2] = o.x.q.y();
    out.quat[3] = o.x.q.z();
    out.clock_offset_s = o.x.tau;
    out.status = static_cast<int8_t>(o.status);
    out.seq = static_cast<int32_t>(state_out);   // +1 per message, 0 first: a consumer counts what it lost
    lcm.publish(cfg.state_channel, &out);
    if (trace && state_out % trace_every == 0) write_trace_row(o);
    ++state_out;
  }

  void write_trace_row(const Output& o) {
    // Fixed precision: 0.1 um, 1 um/s, 1e-7 of a unit quaternion; enough to see any change.
    std::fprintf(trace, "%lld,%d,%.7f,%.7f,%.7f,%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f,%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f\n",
                 static_cast<long long>(o.t_us), static_cast<int>(o.status), o.x.p[0], o.x.p[1], o.x.p[2],
                 o.x.v[0], o.x.v[1], o.x.v[2], o.x.q.w(), o.x.q.x(), o.x.q.y(), o.x.q.z(),
                 o.x.ab[0], o.x.ab[1], o.x.ab[2], o.x.bg[0], o.x.bg[1], o.x.bg[2], o.x.tau);
  }

  void write_trace_counters() {
    const Counters& c = filter.counters();
    std::fprintf(trace,
                 "# counters: imu_in=%lld imu_bad=%lld imu_out_of_order=%lld imu_gaps=%lld mocap_in=%lld "
                 "mocap_untracked=%lld mocap_fused=%lld mocap_gated=%lld mocap_late=%lld mocap_duplicate=%lld "
                 "mocap_too_old=%lld mocap_before_init=%lld replays=%lld resets=%lld inits=%lld state_out=%lld\n",
                 (long long)c.imu_in, (long long)c.imu_bad, (long long)c.imu_out_of_order, (long long)c.imu_gaps,
                 (long long)c.mocap_in, (long long)c.mocap_untracked, (long long)c.mocap_fused,
                 (long long)c.mocap_gated, (long long)c.mocap_late, (long long)c.mocap_duplicate,
                 (long long)c.mocap_too_old, (long long)c.mocap_before_init, (long long)c.replays,
                 (long long)c.resets, (long long)c.inits, (long long)state_out);
  }

  int64_t next_report_us = INT64_MIN;

  void report(int64_t now_us) {
    // Build the report only when one is due (1 Hz): no map updates or strings per sample.
    if (next_report_us != INT64_MIN && now_us < next_report_us) return;
    next_report_us = now_us + 1000000;
    const Counters& c = filter.counters();
    status.set("imu_in", c.imu_in);
    status.set("imu_malformed", imu_malformed);
    status.set("imu_bad", c.imu_bad);
    status.set("imu_out_of_range", c.imu_out_of_range);
    status.set("imu_out_of_order", c.imu_out_of_order);
    status.set("imu_dropped", c.imu_dropped);
    status.set("imu_gaps", c.imu_gaps);
    status.set("mocap_in", c.mocap_in);
    status.set("mocap_malformed", mocap_malformed);
    status.set("mocap_bad", c.mocap_bad);
    status.set("mocap_untracked", c.mocap_untracked);
    status.set("mocap_fused", c.mocap_fused);
    status.set("mocap_gated", c.mocap_gated);
    status.set("mocap_late", c.mocap_late);
    status.set("mocap_out_of_order", c.mocap_out_of_order);
    status.set("mocap_duplicate", c.mocap_duplicate);
    status.set("mocap_too_old", c.mocap_too_old);
    status.set("mocap_before_init", c.mocap_before_init);
    status.set("replays", c.replays);
    status.set("resets", c.resets);
    status.set("inits", c.inits);
    status.set("state_out", state_out);
    status.set("latency_p50_us", latency.percentile_us(0.5));
    status.set("latency_p99_us", latency.percentile_us(0.99));
    static const char* names[] = {"initialising", "ok", "mocap stale", "reset"};
    const int st = std::clamp(static_cast<int>(out.status), 0, 3);
    status.message(std::string("status ") + names[st] + (last_error.empty() ? "" : "; last error: " + last_error) +
                   (rt_note.empty() ? "" : "; real-time priority " + rt_note));
    if (status.maybe_publish(now_us)) latency.clear();  // percentiles over the last report period
  }
};

// --replay: the log's events through the bus handlers, in log order, with no bus traffic.
int replay(App& app, const std::string& log_path, const std::string& trace_path) {
  lcm::LogFile log(log_path, "r");
  if (!log.good()) {
    std::fprintf(stderr, "hhr-eskf: cannot read log %s: %s\n", log_path.c_str(), std::strerror(errno));
    return 1;
  }
  std::FILE* f = trace_path.empty() ? nullptr : std::fopen(trace_path.c_str(), "w");
  if (!trace_path.empty() && !f) {
    std::fprintf(stderr, "hhr-eskf: cannot write trace %s: %s\n", trace_path.c_str(), std::strerror(errno));
    return 1;
  }
  if (f) {
    std::fprintf(f, "# hhr-eskf --replay: every %lld-th STATE_ROBOT of the log's %s and %s, delay method %s\n",
                 static_cast<long long>(app.trace_every), app.cfg.imu_channel.c_str(), app.cfg.mocap_channel.c_str(),
                 to_string(app.cfg.filter.delay));
    std::fputs("t_us,status,px_m,py_m,pz_m,vx_mps,vy_mps,vz_mps,qw,qx,qy,qz,abx_mps2,aby_mps2,abz_mps2,"
               "bgx_radps,bgy_radps,bgz_radps,clock_offset_s\n", f);
  }
  app.trace = f;
  int64_t events = 0;
  while (const lcm::LogEvent* ev = log.readNextEvent()) {
    lcm::ReceiveBuffer rbuf{ev->data, static_cast<uint32_t>(ev->datalen), ev->timestamp};
    if (ev->channel == app.cfg.imu_channel) app.on_imu(&rbuf, ev->channel);
    else if (ev->channel == app.cfg.mocap_channel) app.on_mocap(&rbuf, ev->channel);
    else continue;
    ++events;
  }
  if (f) {
    app.write_trace_counters();
    std::fclose(f);
  }
  std::fprintf(stderr, "hhr-eskf: replayed %lld IMU/mocap events of %s, %lld states%s%s\n",
               static_cast<long long>(events), log_path.c_str(), static_cast<long long>(app.state_out),
               f ? ", trace in " : "", trace_path.c_str());
  return events > 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  hhr::CommonArgs args;
  bool print = false;
  int rt_priority = -1;   // -1: the config's process.rt_priority
  std::string replay_log, trace_path;
  long long trace_every = 50;
  const int rc = hhr::parse_common_args(
      "hhr-eskf", kUsage, argc, argv, args,
      [&](const std::string& a, const std::function<std::string()>& value, std::string& error) {
        if (a == "--print-config") {
          print = true;
        } else if (a == "--rt-priority") {
          rt_priority = std::atoi(value().c_str());
          if (rt_priority < 0 || rt_priority > 99) error = "--rt-priority must be 0..99";
        } else if (a == "--replay") {
          replay_log = value();
        } else if (a == "--trace") {
          trace_path = value();
        } else if (a == "--trace-every") {
          trace_every = std::atoll(value().c_str());
          if (trace_every < 1) error = "--trace-every must be a positive count";
        } else {
          return false;
        }
        return true;
      });
  if (rc != hhr::kContinue) return rc;
  ProcessConfig cfg;
  if (std::string e = load_config(args.config_path, args.overrides, cfg); !e.empty())
    return hhr::config_error("hhr-eskf", "bad configuration: " + e);
  if (print) {
    std::fputs(describe_config(cfg).c_str(), stdout);
    return 0;
  }
  if (!trace_path.empty() && replay_log.empty()) return hhr::config_error("hhr-eskf", "--trace needs --replay LOG");
  if (!replay_log.empty()) {
    lcm::LCM quiet("memq://");   // the handlers publish; in a replay nobody hears it
    if (!quiet.good()) return hhr::kExitBusError;
    auto app = std::make_unique<App>(cfg, quiet);
    app->trace_every = trace_every;
    return replay(*app, replay_log, trace_path);
  }
  const std::unique_ptr<lcm::LCM> bus = hhr::open_bus("hhr-eskf", args.lcm_url);
  if (!bus) return hhr::kExitBusError;
  lcm::LCM& lcm = *bus;
  if (rt_priority >= 0) cfg.rt_priority = rt_priority;
  const hhr::RealTime rt = hhr::request_realtime(cfg.rt_priority, "hhr-eskf");
  // The filter holds its buffers inline (a few hundred kB): keep it off the stack.
  auto app = std::make_unique<App>(cfg, lcm);
  hhr::report_realtime(app->status, rt);
  app->rt_note = rt.refused;
  hhr::deep_queue(lcm.subscribe(cfg.imu_channel, &App::on_imu, app.get()), cfg.imu_channel);
  hhr::deep_queue(lcm.subscribe(cfg.mocap_channel, &App::on_mocap, app.get()), cfg.mocap_channel);
  std::fprintf(stderr, "hhr-eskf: delay method %s, listening on %s and %s\n", to_string(cfg.filter.delay),
               cfg.imu_channel.c_str(), cfg.mocap_channel.c_str());
  return hhr::run_until_stopped("hhr-eskf", lcm);
}
