// hhr-ik: STATE_ROBOT + EE_TARGET in, JOINT_CMD out for every state sample.
// Thin LCM glue around hhr::ik::IkProcessor (see README.md).
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <unistd.h>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "hhr/ee_target2_t.hpp"
#include "hhr/ik/config.hpp"
#include "hhr/ik/processor.hpp"
#include "hhr/joint_cmd2_t.hpp"
#include "hhr/joint_state2_t.hpp"
#include "hhr/latency.hpp"
#include "hhr/process.hpp"
#include "hhr/state2_t.hpp"

namespace {

static_assert(hhr::state2_t::STATUS_INITIALISING == hhr::ik::kStateInitialising);
static_assert(hhr::state2_t::STATUS_OK == hhr::ik::kStateOk);
static_assert(hhr::state2_t::STATUS_MOCAP_STALE == hhr::ik::kStateMocapStale);
static_assert(hhr::state2_t::STATUS_RESET == hhr::ik::kStateReset);
static_assert(hhr::joint_cmd2_t::STATUS_OK == hhr::ik::kCmdOk);
static_assert(hhr::joint_cmd2_t::STATUS_HOLD_NO_TARGET == hhr::ik::kCmdHoldNoTarget);
static_assert(hhr::joint_cmd2_t::STATUS_HOLD_STALE == hhr::ik::kCmdHoldStale);
static_assert(hhr::joint_cmd2_t::STATUS_HOLD_INVALID == hhr::ik::kCmdHoldInvalid);

const char* kUsage =
    "usage: hhr-ik --robot five_axis|single_axis [--config FILE] [--set section.key=value]... [--lcm-url URL]\n"
    "\n"
    "Inverse kinematics at state rate: for every STATE_ROBOT (hhr.state2_t) solves the latest\n"
    "EE_TARGET (hhr.ee_target2_t) and publishes JOINT_CMD (hhr.joint_cmd2_t): five_axis\n"
    "angle = [alpha1, alpha2, alpha3, pitch, yaw] rad; single_axis angle = [gantry position] m.\n"
    "Holds the last valid command (status says why) on a stale/invalid state, no target or a\n"
    "malformed target. With process.pose_timeout_s > 0 it watches the pose by the drives' clock\n"
    "(process.clock_channel, hhr.joint_state2_t): no STATE_ROBOT for that long, and every clock\n"
    "message gets a command that retracts the tool (five_axis: workspace.retract_m), tool off.\n"
    "RIG_STATUS once a second of bus time with counters.\n"
    "\n"
    "  --robot R      five_axis or single_axis\n"
    "  --config FILE  robot config (default: config/robots/R.toml of the source tree)\n"
    "  --set K=V      override a config value, e.g. --set workspace.radius_m=0.05\n"
    "  --lcm-url URL  LCM URL (default $LCM_DEFAULT_URL)\n"
    "  --rt-priority N  SCHED_FIFO priority 1-99 if permitted, 0 = normal (default: process.rt_priority;\n"
    "                 RIG_STATUS rt_priority says what it got)\n";

std::string default_config(const std::string& robot) {
  // build/bin/hhr-ik -> <repo>/config/robots/<robot>.toml; else relative to the cwd.
  char buf[4096];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof(buf) - 1);
  std::string rel = "config/robots/" + robot + ".toml";
  if (n > 0) {
    buf[n] = 0;
    std::string exe(buf);
    for (int up = 0; up < 3; ++up) exe = exe.substr(0, exe.find_last_of('/'));
    const std::string p = exe + "/" + rel;
    if (access(p.c_str(), R_OK) == 0) return p;
  }
  return rel;
}

class Node {
 public:
  Node(lcm::LCM& lcm, std::unique_ptr<hhr::ik::Robot> robot, const hhr::ik::ProcessConfig& pc)
      : lcm_(lcm), proc_(std::move(robot), pc), pc_(pc), status_(lcm, "hhr-ik") {
    // Raw subscriptions, decoded here, so undecodable payloads are counted
    // (a typed subscription would only print them).
    hhr::deep_queue(lcm_.subscribe(pc.state_channel, &Node::on_state_raw, this), pc.state_channel);
    hhr::deep_queue(lcm_.subscribe(pc.target_channel, &Node::on_target_raw, this), pc.target_channel);
    if (pc.pose_timeout_s > 0)
      hhr::deep_queue(lcm_.subscribe(pc.clock_channel, &Node::on_clock_raw, this), pc.clock_channel);
  }

  void realtime(const hhr::RealTime& rt) { hhr::report_realtime(status_, rt); }

  // Decodes one raw payload into m; an undecodable one is counted and named in RIG_STATUS.
  template <class M>
  bool decode(const lcm::ReceiveBuffer* rb, const std::string& ch, M& m, int64_t& undecodable) {
    if (m.decode(rb->data, 0, static_cast<int>(rb->data_size)) == static_cast<int>(rb->data_size)) return true;
    ++undecodable;
    status_.message("undecodable payload on " + ch);
    return false;
  }

  void on_state_raw(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    if (!decode(rb, ch, state_msg_, state_undecodable_)) return;
    state_gaps_.add(state_msg_.seq);
    on_state(rb, ch, &state_msg_);
  }

  void on_target_raw(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    if (!decode(rb, ch, target_msg_, target_undecodable_)) return;
    target_gaps_.add(target_msg_.seq);
    on_target(rb, ch, &target_msg_);
  }

  void on_clock_raw(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    if (!decode(rb, ch, clock_msg_, clock_undecodable_)) return;
    clock_gaps_.add(clock_msg_.seq);
    hhr::ik::CmdOut o;
    const bool was_lost = proc_.pose_lost();
    if (!proc_.on_clock(clock_msg_.utime, &o)) return;
    if (!was_lost) {
      char why[256];
      std::snprintf(why, sizeof why, "pose lost: no %s for %.3f s of %s time; the tool is retracted until the "
                    "pose and a fresh target come back", pc_.state_channel.c_str(), pc_.pose_timeout_s, ch.c_str());
      status_.message(why);
      std::fprintf(stderr, "hhr-ik: %s\n", why);
    }
    publish(o);
    report(clock_msg_.utime);
  }

  void on_target(const lcm::ReceiveBuffer*, const std::string&, const hhr::ee_target2_t* m) {
    hhr::ik::TargetIn t;
    t.utime = m->utime;
    std::copy(m->pos, m->pos + 3, t.pos);
    std::copy(m->axis, m->axis + 3, t.axis);
    t.tool_on = m->tool_on;
    if (!proc_.on_target(t)) status_.message(std::string("rejected EE_TARGET: ") + hhr::ik::target_problem(t));
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const hhr::state2_t* m) {
    const auto t0 = std::chrono::steady_clock::now();
    hhr::ik::StateIn s;
    s.utime = m->utime;
    std::copy(m->pos, m->pos + 3, s.pos);
    std::copy(m->quat, m->quat + 4, s.quat);
    std::copy(m->pos_std, m->pos_std + 3, s.pos_std);
    s.status = m->status;
    const hhr::ik::CmdOut o = proc_.on_state(s);
    if (o.status == hhr::ik::kCmdHoldStale)
      if (const char* why = hhr::ik::state_problem(s)) status_.message(std::string("rejected STATE_ROBOT: ") + why);
    publish(o);
    lat_.add_us(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    report(m->utime);
  }

  void publish(const hhr::ik::CmdOut& o) {
    cmd_.utime = o.utime;
    cmd_.n = o.n;
    cmd_.angle.assign(o.angle, o.angle + o.n);
    cmd_.reachable = o.reachable;
    cmd_.clamp_dist_m = o.clamp_dist_m;
    cmd_.tool_on = o.tool_on;
    cmd_.status = o.status;
    cmd_.seq = cmd_seq_++;   // +1 per message, 0 first: a consumer counts what it lost
    lcm_.publish(pc_.cmd_channel, &cmd_);
  }

  void report(int64_t now_us) {
    // Gather the counters only when a report is due (once a second of bus
    // time); the percentiles cost a few microseconds.
    if (next_report_us_ != INT64_MIN && now_us < next_report_us_) return;
    next_report_us_ = now_us + 1000000;
    const hhr::ik::Counters& c = proc_.counters();
    status_.set("state_in", c.state_in);
    status_.set("target_in", c.target_in);
    status_.set("cmd_out", c.cmd_out);
    status_.set("state_rejected", c.state_rejected);
    status_.set("state_not_ok", c.state_not_ok);
    status_.set("state_out_of_order", c.state_out_of_order);
    status_.set("target_rejected", c.target_rejected);
    status_.set("hold_no_target", c.hold_no_target);
    status_.set("hold_stale", c.hold_stale);
    status_.set("hold_invalid", c.hold_invalid);
    status_.set("clamped", c.clamped);
    status_.set("unsolvable", c.unsolvable);
    status_.set("guard_tripped", c.guard_tripped);
    if (pc_.pose_timeout_s > 0) {
      status_.set("clock_in", c.clock_in);
      status_.set("pose_lost", c.pose_lost);
      status_.set("retract_out", c.retract_out);
      status_.set("target_before_loss", c.target_before_loss);
      status_.set("clock_undecodable", clock_undecodable_);
      status_.set("missed:" + pc_.clock_channel, clock_gaps_.missed);
    }
    status_.set("state_undecodable", state_undecodable_);
    status_.set("target_undecodable", target_undecodable_);
    status_.set("missed:" + pc_.state_channel, state_gaps_.missed);
    status_.set("missed:" + pc_.target_channel, target_gaps_.missed);
    // The main's own time from receipt to publish (wall clock, for reporting
    // only), over the last report period.
    status_.set("latency_p50_us", lat_.percentile_us(0.5));
    status_.set("latency_p99_us", lat_.percentile_us(0.99));
    if (status_.maybe_publish(now_us)) lat_.clear();
  }

 private:
  lcm::LCM& lcm_;
  hhr::ik::IkProcessor proc_;
  hhr::ik::ProcessConfig pc_;
  hhr::StatusReporter status_;
  hhr::joint_cmd2_t cmd_{};
  int32_t cmd_seq_ = 0;
  hhr::SeqGaps state_gaps_, target_gaps_, clock_gaps_;   // what this process missed of its inputs
  hhr::LatencyTracker lat_;
  int64_t next_report_us_ = INT64_MIN;
  hhr::state2_t state_msg_{};
  hhr::ee_target2_t target_msg_{};
  hhr::joint_state2_t clock_msg_{};
  int64_t state_undecodable_ = 0, target_undecodable_ = 0, clock_undecodable_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  hhr::CommonArgs args;
  std::string robot;
  int rt_priority = -1;   // -1: the config's process.rt_priority
  const int rc = hhr::parse_common_args(
      "hhr-ik", kUsage, argc, argv, args,
      [&](const std::string& a, const std::function<std::string()>& value, std::string& error) {
        if (a == "--robot") {
          robot = value();
        } else if (a == "--rt-priority") {
          const std::string v = value();
          char* end = nullptr;
          const long p = std::strtol(v.c_str(), &end, 10);
          if (v.empty() || *end != 0 || p < 0 || p > 99) error = "--rt-priority must be 0..99 (got '" + v + "')";
          else rt_priority = static_cast<int>(p);
        } else {
          return false;
        }
        return true;
      });
  if (rc != hhr::kContinue) return rc;
  if (robot != "five_axis" && robot != "single_axis")
    return hhr::config_error("hhr-ik", "--robot must be five_axis or single_axis (got '" + robot + "')");
  const std::string config = args.config_path.empty() ? default_config(robot) : args.config_path;

  std::unique_ptr<hhr::ik::Robot> r;
  hhr::ik::ProcessConfig pc;
  try {
    if (robot == "five_axis") {
      const hhr::ik::FiveAxisFile f = hhr::ik::load_five_axis(config, args.overrides);
      r = hhr::ik::make_five_axis(f.kin);
      pc = f.process;
    } else {
      const hhr::ik::SingleAxisFile f = hhr::ik::load_single_axis(config, args.overrides);
      r = hhr::ik::make_single_axis(f.kin);
      pc = f.process;
    }
  } catch (const hhr::ik::ConfigError& e) {
    return hhr::config_error("hhr-ik", std::string("bad configuration: ") + e.what());
  }

  const std::unique_ptr<lcm::LCM> bus = hhr::open_bus("hhr-ik", args.lcm_url);
  if (!bus) return hhr::kExitBusError;
  if (rt_priority >= 0) pc.rt_priority = rt_priority;
  const hhr::RealTime rt = hhr::request_realtime(pc.rt_priority, "hhr-ik");
  Node node(*bus, std::move(r), pc);
  node.realtime(rt);
  return hhr::run_until_stopped("hhr-ik", *bus);
}
