// hhr-logger: record every LCM channel to an lcm-logger format file.
//
// The same file format (lcm_eventlog) as lcm-logger, so lcm-logplayer and
// every LCM log tool read it. It exists because lcm-logger leaves LCM's
// default queue of 30 messages per subscription in place: on a busy 2-core
// machine at the 1 kHz IMU rate that drops messages (measured: 3221 of 20000
// IMU samples lost with the simulator at x3 while a build ran). This logger
// sets a deep queue and writes from the handler (buffered stdio), and reports
// what it recorded when it stops. Its first event is the log's manifest
// (LOG_MANIFEST, manifest.hpp): what the log was recorded from.
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>
#include <sys/time.h>

#include <lcm/lcm.h>

#include "hhr/process.hpp"
#include "manifest.hpp"

namespace {

struct Logger {
  lcm_eventlog_t* log = nullptr;
  long long events = 0;
  long long bytes = 0;
  long long failed = 0;
};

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
  long long since_flush = 0;
  while (!hhr::stop_requested()) {
    int rc = lcm_handle_timeout(lcm, 100);
    if (rc < 0) break;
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
  std::fprintf(stderr, "hhr-logger: %lld events, %lld bytes to %s%s\n", lg.events, lg.bytes, path.c_str(),
               lg.failed ? " (some writes FAILED)" : "");
  return lg.failed ? 1 : 0;
}
