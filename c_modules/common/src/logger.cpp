// hhr-logger: record every LCM channel to an lcm-logger format file.
//
// The same file format (lcm_eventlog) as lcm-logger, so lcm-logplayer and
// every LCM log tool read it. It exists because lcm-logger leaves LCM's
// default queue of 30 messages per subscription in place: on a busy 2-core
// machine at the 1 kHz IMU rate that drops messages (measured: 3221 of 20000
// IMU samples lost with the simulator at x3 while a build ran). This logger
// sets a deep queue and writes from the handler (buffered stdio), and reports
// what it recorded when it stops. Its first event is the log's manifest
// (LOG_MANIFEST, manifest.hpp): what the log was recorded from. It also counts,
// per channel whose type has a sequence number (imu_t.seq, rigid_body_t.frame,
// paint_update_t.seq and every *2_t type's seq), the messages it never got, and reports them
// (missed:<CHANNEL>) with its other counters in RIG_STATUS once a second (wall
// clock: the logger has no bus time).
#include <csignal>
#include <cstdio>
#include <algorithm>
#include <array>
#include <cstring>
#include <string>
#include <vector>
#include <sys/time.h>

#include <map>

#include <lcm/lcm.h>

#include "hhr/imu_t.hpp"
#include "hhr/state2_t.hpp"
#include "hhr/ee_target2_t.hpp"
#include "hhr/joint_cmd2_t.hpp"
#include "hhr/joint_state2_t.hpp"
#include "hhr/gantry_cmd2_t.hpp"
#include "hhr/valve_schedule2_t.hpp"
#include "hhr/valve_state2_t.hpp"
#include "hhr/trigger2_t.hpp"
#include "hhr/line_progress2_t.hpp"
#include "hhr/alignment2_t.hpp"
#include "hhr/trial_event2_t.hpp"
#include "hhr/paint_update_t.hpp"
#include "hhr/process.hpp"
#include "hhr/rigid_body_t.hpp"
#include "manifest.hpp"

namespace {

struct Logger {
  lcm_eventlog_t* log = nullptr;
  long long events = 0;
  long long bytes = 0;
  long long failed = 0;
  long long undecodable = 0;               // a known sequenced type that did not decode
  std::map<std::string, hhr::SeqGaps> seq;  // channel -> gaps
  hhr::imu_t imu{};
  hhr::rigid_body_t body{};
  hhr::paint_update_t paint{};
};

int64_t fingerprint(const void* data, uint32_t size) {
  if (size < 8) return 0;
  const auto* b = static_cast<const uint8_t*>(data);
  uint64_t h = 0;
  for (int i = 0; i < 8; ++i) h = (h << 8) | b[i];
  return static_cast<int64_t>(h);
}

// The *2_t types: int64 utime then int32 seq first, so seq is read at byte 16 of the
// payload (after the 8-byte fingerprint) without decoding the message.
const std::array<int64_t, 11> kSeqAt16 = {
    hhr::state2_t::getHash(),       hhr::ee_target2_t::getHash(),      hhr::joint_cmd2_t::getHash(),
    hhr::joint_state2_t::getHash(), hhr::gantry_cmd2_t::getHash(),     hhr::valve_schedule2_t::getHash(),
    hhr::valve_state2_t::getHash(), hhr::trigger2_t::getHash(),        hhr::line_progress2_t::getHash(),
    hhr::alignment2_t::getHash(),   hhr::trial_event2_t::getHash()};

// The sequence number of a message whose type has one; false for other types.
bool sequence_of(Logger& lg, const lcm_recv_buf_t* rb, int64_t& seq) {
  const int64_t fp = fingerprint(rb->data, rb->data_size);
  const int n = static_cast<int>(rb->data_size);
  bool known = true, ok = false;
  if (std::find(kSeqAt16.begin(), kSeqAt16.end(), fp) != kSeqAt16.end()) {
    ok = n >= 20;
    if (ok) {
      const auto* b = static_cast<const uint8_t*>(rb->data) + 16;
      seq = static_cast<int32_t>((uint32_t{b[0]} << 24) | (uint32_t{b[1]} << 16) | (uint32_t{b[2]} << 8) | b[3]);
    }
  } else if (fp == hhr::imu_t::getHash()) {
    ok = lg.imu.decode(rb->data, 0, n) == n, seq = lg.imu.seq;
  } else if (fp == hhr::rigid_body_t::getHash()) {
    ok = lg.body.decode(rb->data, 0, n) == n, seq = lg.body.frame;
  } else if (fp == hhr::paint_update_t::getHash()) {
    ok = lg.paint.decode(rb->data, 0, n) == n, seq = lg.paint.seq;
  } else {
    known = false;
  }
  if (known && !ok) ++lg.undecodable;
  return known && ok;
}

void on_message(const lcm_recv_buf_t* rbuf, const char* channel, void* user) {
  auto* lg = static_cast<Logger*>(user);
  lcm_eventlog_event_t ev{};
  ev.timestamp = rbuf->recv_utime;
  ev.channellen = static_cast<int32_t>(std::strlen(channel));
  ev.datalen = static_cast<int32_t>(rbuf->data_size);
  ev.channel = const_cast<char*>(channel);
  ev.data = rbuf->data;
  if (lcm_eventlog_write_event(lg->log, &ev) != 0) {
    ++lg->failed;
    return;
  }
  ++lg->events;
  lg->bytes += rbuf->data_size;
  int64_t seq = 0;
  if (sequence_of(*lg, rbuf, seq)) lg->seq[channel].add(seq);
}

void report(hhr::StatusReporter& status, const Logger& lg, int64_t now_us) {
  status.set("events", lg.events);
  status.set("bytes", lg.bytes);
  status.set("write_failed", lg.failed);
  status.set("undecodable", lg.undecodable);
  for (const auto& [ch, g] : lg.seq) status.set("missed:" + ch, g.missed);
  status.maybe_publish(now_us);
}

int64_t wall_us() {
  timeval tv{};
  gettimeofday(&tv, nullptr);
  return static_cast<int64_t>(tv.tv_sec) * 1000000 + tv.tv_usec;
}

// Messages a subscription may queue before LCM drops: 20 s at 5000 msg/s.
constexpr int kQueueCapacity = 100000;

}  // namespace

int main(int argc, char** argv) {
  std::string url, path, channels = ".*", rig_config;
  bool force = false;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::puts(
          "usage: hhr-logger [--force] [--rig PROCMAN_FILE] [--lcm-url URL] [--channel REGEX] FILE\n"
          "Record every LCM message to FILE in lcm-logger's format (lcm-logplayer\n"
          "replays it), with a deep subscription queue so a busy machine loses\n"
          "nothing. Stops on SIGINT/SIGTERM and prints what it recorded.\n"
          "The first event is the log's manifest (channel LOG_MANIFEST, hhr.log_manifest_t):\n"
          "the --rig config's text and the files it names (with $VARS expanded, and the\n"
          "files those name), their seed lines, the git revision of the working directory,\n"
          "versions. Run it from the repository root (as the rigs do).");
      return 0;
    } else if (a == "-f" || a == "--force") {
      force = true;
    } else if (a == "--lcm-url" && i + 1 < argc) {
      url = argv[++i];
    } else if (a == "--rig" && i + 1 < argc) {
      rig_config = argv[++i];
    } else if (a == "--channel" && i + 1 < argc) {
      channels = argv[++i];
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "hhr-logger: unknown option %s (see --help)\n", a.c_str());
      return 2;
    } else if (path.empty()) {
      path = a;
    } else {
      std::fprintf(stderr, "hhr-logger: one FILE only (see --help)\n");
      return 2;
    }
  }
  if (path.empty()) {
    std::fprintf(stderr, "hhr-logger: no output FILE given (see --help)\n");
    return 2;
  }
  if (!force) {
    if (FILE* f = std::fopen(path.c_str(), "r")) {
      std::fclose(f);
      std::fprintf(stderr, "hhr-logger: %s exists; use --force to overwrite\n", path.c_str());
      return 1;
    }
  }
  Logger lg;
  lg.log = lcm_eventlog_create(path.c_str(), "w");
  if (!lg.log) {
    std::fprintf(stderr, "hhr-logger: cannot create %s: %s\n", path.c_str(), std::strerror(errno));
    return 1;
  }
  {
    hhr::log_manifest_t man = hhr::build_manifest(rig_config, argc, argv);
    std::vector<uint8_t> buf(man.getEncodedSize());
    man.encode(buf.data(), 0, static_cast<int>(buf.size()));
    lcm_eventlog_event_t ev{};
    ev.timestamp = man.utime;
    ev.channellen = static_cast<int32_t>(std::strlen("LOG_MANIFEST"));
    ev.datalen = static_cast<int32_t>(buf.size());
    ev.channel = const_cast<char*>("LOG_MANIFEST");
    ev.data = buf.data();
    if (lcm_eventlog_write_event(lg.log, &ev) != 0) {
      std::fprintf(stderr, "hhr-logger: cannot write the manifest to %s: %s\n", path.c_str(), std::strerror(errno));
      return 1;
    }
    std::fflush(lg.log->f);
    if (!rig_config.empty() && man.rig_config.rfind("(could not read", 0) == 0)
      std::fprintf(stderr, "hhr-logger: warning: --rig %s: cannot read it; the manifest says so\n", rig_config.c_str());
  }
  url = hhr::lcm_url(url);
  lcm_t* lcm = lcm_create(url.c_str());
  if (!lcm) {
    std::fprintf(stderr, "hhr-logger: cannot open LCM %s\n", url.c_str());
    return 1;
  }
  lcm_subscription_t* sub = lcm_subscribe(lcm, channels.c_str(), on_message, &lg);
  lcm_subscription_set_queue_capacity(sub, kQueueCapacity);
  hhr::install_stop_handlers();
  lcm::LCM bus(lcm);   // the same instance, for the status reporter's publish
  hhr::StatusReporter status(bus, "hhr-logger");
  long long since_flush = 0;
  int64_t next_report_us = 0;
  while (!hhr::stop_requested()) {
    int rc = lcm_handle_timeout(lcm, 100);
    if (rc < 0) break;
    if (const int64_t now = wall_us(); now >= next_report_us) {
      report(status, lg, now);
      next_report_us = now + 1000000;
    }
    // flush at least every ~100 ms of traffic so a crash loses little
    if (rc == 0 || lg.events - since_flush > 500) {
      std::fflush(lg.log->f);
      since_flush = lg.events;
    }
  }
  // take what is already queued before closing
  while (lcm_handle_timeout(lcm, 0) > 0) {
  }
  lcm_unsubscribe(lcm, sub);
  lcm_destroy(lcm);
  lcm_eventlog_destroy(lg.log);
  long long missed = 0;
  for (const auto& [ch, g] : lg.seq) missed += g.missed;
  std::fprintf(stderr, "hhr-logger: %lld events, %lld bytes to %s%s; %lld missed (sequence gaps)\n", lg.events,
               lg.bytes, path.c_str(), lg.failed ? " (some writes FAILED)" : "", missed);
  for (const auto& [ch, g] : lg.seq)
    if (g.missed) std::fprintf(stderr, "hhr-logger:   %s: %lld missed\n", ch.c_str(), static_cast<long long>(g.missed));
  return lg.failed ? 1 : 0;
}
