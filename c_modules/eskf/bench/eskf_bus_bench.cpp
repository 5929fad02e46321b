// hhr-eskf-bus-bench: process latency of a running hhr-eskf over the real bus.
//
// Publishes a synthetic recording in real time (1 kHz IMU, 100 Hz mocap
// published 13 ms after capture), receives STATE_ROBOT and RIG_STATUS, and
// prints one JSON line with
//   process_us:    IMU received -> STATE_ROBOT published, measured inside
//                  hhr-eskf (its RIG_STATUS latency_p50_us / latency_p99_us,
//                  percentiles over its last 1 s report period, 1 us bins);
//   round_trip_us: IMU published here -> STATE_ROBOT received here (two bus
//                  hops plus the process: an upper bound).
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "hhr/eskf/sim.hpp"
#include "hhr/imu_t.hpp"
#include "hhr/process.hpp"
#include "hhr/process_status_t.hpp"
#include "hhr/rigid_body_t.hpp"
#include "hhr/state2_t.hpp"

using namespace hhr::eskf;
using Clock = std::chrono::steady_clock;

namespace {

// Runs on its own thread with its own LCM instance, blocking in handle(), so
// replies are timestamped as they arrive.
struct Receiver {
  explicit Receiver(std::size_t n) : sent_ns(n) {
    for (auto& a : sent_ns) a.store(0);
  }
  std::vector<std::atomic<int64_t>> sent_ns;  // by IMU sample index (utime / 1000): publish time
  std::vector<double> rtt_us;
  std::vector<int64_t> p50s, p99s;
  int64_t states = 0;
  int8_t last_status = -1;

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const hhr::state2_t* m) {
    const auto now = Clock::now();
    ++states;
    last_status = m->status;
    const int64_t i = m->utime / 1000;
    if (i < 0 || i >= static_cast<int64_t>(sent_ns.size())) return;
    const int64_t t = sent_ns[i].exchange(0);
    if (t == 0) return;
    rtt_us.push_back((std::chrono::duration_cast<std::chrono::nanoseconds>(now.time_since_epoch()).count() - t) * 1e-3);
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const hhr::process_status_t* m) {
    if (m->process != "hhr-eskf") return;
    for (int i = 0; i < m->n_counters; ++i) {
      if (m->counter_name[i] == "latency_p50_us") p50s.push_back(m->counter_value[i]);
      if (m->counter_name[i] == "latency_p99_us") p99s.push_back(m->counter_value[i]);
    }
  }
};

double pct(std::vector<double> v, double p) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(p * (v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  double duration = 10;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::puts(
          "usage: hhr-eskf-bus-bench [--duration S]\n"
          "Publishes IMU and MOCAP_ROBOT in real time to a running hhr-eskf ($LCM_DEFAULT_URL) and\n"
          "prints one JSON line with its process latency (IMU received -> STATE_ROBOT published).");
      return 0;
    }
    if (a == "--duration" && i + 1 < argc) {
      duration = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "hhr-eskf-bus-bench: unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  if (!(duration >= 3)) {
    std::fprintf(stderr, "hhr-eskf-bus-bench: --duration must be >= 3\n");
    return 2;
  }
  // Real-time priority where permitted (threads inherit it), so the bench's own
  // scheduling on a shared machine disturbs the round trip as little as possible.
  sched_param sp{};
  sp.sched_priority = 40;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
    std::fprintf(stderr, "hhr-eskf-bus-bench: SCHED_FIFO not permitted; round trips include scheduling delays\n");
  lcm::LCM lcm(hhr::lcm_url(""));
  if (!lcm.good()) {
    std::fprintf(stderr, "hhr-eskf-bus-bench: cannot open the LCM bus\n");
    return 1;
  }
  const sim::Trajectory traj(7, duration + 0.5, 20.0, 10.0);
  const sim::Recording rec = sim::record(traj, sim::ImuModel{}, sim::MocapModel{}, 8);
  const auto plan = sim::schedule(rec, false);
  Receiver rx(rec.imu.size());
  lcm::LCM rx_lcm(hhr::lcm_url(""));
  rx_lcm.subscribe("STATE_ROBOT", &Receiver::on_state, &rx);
  rx_lcm.subscribe("RIG_STATUS", &Receiver::on_status, &rx);
  std::atomic<bool> stop{false};
  std::thread rx_thread([&] {
    while (!stop) rx_lcm.handleTimeout(50);
  });

  const auto start = Clock::now();
  for (const sim::Delivery& d : plan) {
    if (d.is_imu) {
      const sim::ImuEvent& e = rec.imu[d.imu_index];
      const auto due = start + std::chrono::microseconds(e.s.t_us);
      std::this_thread::sleep_until(due);
      hhr::imu_t m{};
      m.utime = e.s.t_us;
      for (int k = 0; k < 3; ++k) m.accel[k] = e.s.accel[k], m.gyro[k] = e.s.gyro[k];
      m.seq = e.s.seq;
      rx.sent_ns[d.imu_index] =
          std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
      lcm.publish("IMU", &m);
    } else {
      hhr::rigid_body_t m{};
      m.utime = d.m.stamp_us;
      m.utime_recv = d.m.recv_us;
      m.body = "ROBOT";
      for (int k = 0; k < 3; ++k) m.pos[k] = d.m.pos[k];
      m.quat[0] = d.m.quat.w(), m.quat[1] = d.m.quat.x(), m.quat[2] = d.m.quat.y(), m.quat[3] = d.m.quat.z();
      m.tracked = true;
      lcm.publish("MOCAP_ROBOT", &m);
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the last replies and one more RIG_STATUS
  stop = true;
  rx_thread.join();
  // Skip the first report (it covers start-up) when there are several.
  std::vector<double> p50(rx.p50s.begin() + (rx.p50s.size() > 2), rx.p50s.end());
  std::vector<double> p99(rx.p99s.begin() + (rx.p99s.size() > 2), rx.p99s.end());
  std::printf(
      "{\"bench\":\"eskf-bus\",\"imu_sent\":%zu,\"states_received\":%lld,\"status_reports\":%zu,"
      "\"process_us\":{\"p50_median\":%.0f,\"p99_median\":%.0f,\"p99_max\":%.0f},"
      "\"round_trip_us\":{\"p50\":%.1f,\"p99\":%.1f,\"max\":%.1f},\"last_status\":%d}\n",
      rec.imu.size(), static_cast<long long>(rx.states), rx.p99s.size(), pct(p50, 0.5), pct(p99, 0.5),
      pct(p99, 1.0), pct(rx.rtt_us, 0.5), pct(rx.rtt_us, 0.99), pct(rx.rtt_us, 1.0), rx.last_status);
  return rx.rtt_us.empty() ? 1 : 0;
}
