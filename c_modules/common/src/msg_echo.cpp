// hhr-msg-echo: decode LCM payloads with the C++ bindings and encode them again.
//
//   hhr-msg-echo IN OUT            re-encode each length-prefixed payload of IN into OUT
//   hhr-msg-echo --publish IN      publish each payload of IN on channel HHR_ECHO_<type>
//
// Files hold records of a 4-byte big-endian length followed by the payload.
// Used by the cross-language tests (Python encodes, C++ decodes and re-encodes,
// Python checks the bytes and values come back unchanged).
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "hhr/alignment2_t.hpp"
#include "hhr/ee_target2_t.hpp"
#include "hhr/gantry_cmd2_t.hpp"
#include "hhr/imu_t.hpp"
#include "hhr/state_t.hpp"  // deprecated: old logs
#include "hhr/ee_target_t.hpp"  // deprecated: old logs
#include "hhr/joint_cmd_t.hpp"  // deprecated: old logs
#include "hhr/joint_state_t.hpp"  // deprecated: old logs
#include "hhr/gantry_cmd_t.hpp"  // deprecated: old logs
#include "hhr/valve_schedule_t.hpp"  // deprecated: old logs
#include "hhr/valve_state_t.hpp"  // deprecated: old logs
#include "hhr/trigger_t.hpp"  // deprecated: old logs
#include "hhr/line_progress_t.hpp"  // deprecated: old logs
#include "hhr/alignment_t.hpp"  // deprecated: old logs
#include "hhr/trial_event_t.hpp"  // deprecated: old logs
#include "hhr/joint_cmd2_t.hpp"
#include "hhr/joint_state2_t.hpp"
#include "hhr/line_progress2_t.hpp"
#include "hhr/log_manifest_t.hpp"
#include "hhr/paint_state_t.hpp"
#include "hhr/paint_update_t.hpp"
#include "hhr/process.hpp"
#include "hhr/process_status_t.hpp"
#include "hhr/rigid_body_t.hpp"
#include "hhr/state2_t.hpp"
#include "hhr/trial_event2_t.hpp"
#include "hhr/trigger2_t.hpp"
#include "hhr/valve_schedule2_t.hpp"
#include "hhr/valve_state2_t.hpp"

namespace {

using Bytes = std::vector<uint8_t>;

// Decode as T and encode again; false if the payload does not decode.
template <typename T>
bool reencode(const Bytes& in, Bytes& out, std::string& name) {
  T msg;
  if (msg.decode(in.data(), 0, static_cast<int>(in.size())) != static_cast<int>(in.size())) return false;
  out.resize(msg.getEncodedSize());
  msg.encode(out.data(), 0, static_cast<int>(out.size()));
  name = T::getTypeName();
  return true;
}

struct Codec {
  int64_t hash;
  std::function<bool(const Bytes&, Bytes&, std::string&)> fn;
};

template <typename T>
Codec codec() {
  return {T::getHash(), reencode<T>};
}

const std::vector<Codec>& codecs() {
  static const std::vector<Codec> all = {
      codec<hhr::imu_t>(),           codec<hhr::rigid_body_t>(),   codec<hhr::state2_t>(),
      codec<hhr::ee_target2_t>(),     codec<hhr::joint_cmd2_t>(),    codec<hhr::joint_state2_t>(),
      codec<hhr::gantry_cmd2_t>(),    codec<hhr::valve_schedule2_t>(), codec<hhr::trigger2_t>(),
      codec<hhr::line_progress2_t>(), codec<hhr::paint_state_t>(),  codec<hhr::alignment2_t>(),
      codec<hhr::trial_event2_t>(),   codec<hhr::process_status_t>(), codec<hhr::valve_state2_t>(),
      codec<hhr::paint_update_t>(),
      codec<hhr::log_manifest_t>(),
      // deprecated (old logs), until 2027-06-30
      codec<hhr::state_t>(),
      codec<hhr::ee_target_t>(),
      codec<hhr::joint_cmd_t>(),
      codec<hhr::joint_state_t>(),
      codec<hhr::gantry_cmd_t>(),
      codec<hhr::valve_schedule_t>(),
      codec<hhr::valve_state_t>(),
      codec<hhr::trigger_t>(),
      codec<hhr::line_progress_t>(),
      codec<hhr::alignment_t>(),
      codec<hhr::trial_event_t>(),
  };
  return all;
}

bool read_records(const char* path, std::vector<Bytes>& out) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return false;
  uint8_t len[4];
  while (f.read(reinterpret_cast<char*>(len), 4)) {
    uint32_t n = (uint32_t(len[0]) << 24) | (uint32_t(len[1]) << 16) | (uint32_t(len[2]) << 8) | len[3];
    Bytes b(n);
    if (!f.read(reinterpret_cast<char*>(b.data()), n)) return false;
    out.push_back(std::move(b));
  }
  return true;
}

int64_t fingerprint(const Bytes& b) {
  int64_t h = 0;
  for (int i = 0; i < 8; ++i) h = (h << 8) | b[i];
  return h;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::puts(
        "usage: hhr-msg-echo IN OUT | hhr-msg-echo --publish IN\n"
        "Decode length-prefixed hhr payloads with the C++ bindings and re-encode them\n"
        "into OUT, or publish them on channel HHR_ECHO_<type> ($LCM_DEFAULT_URL).");
    return 0;
  }
  const bool publish = argc == 3 && !std::strcmp(argv[1], "--publish");
  if (!publish && argc != 3) {
    std::fprintf(stderr, "hhr-msg-echo: expected IN OUT or --publish IN (see --help)\n");
    return 2;
  }
  std::vector<Bytes> records;
  const char* in_path = publish ? argv[2] : argv[1];
  if (!read_records(in_path, records)) {
    std::fprintf(stderr, "hhr-msg-echo: cannot read records from %s\n", in_path);
    return 1;
  }
  lcm::LCM lcm(publish ? hhr::lcm_url("") : "memq://");
  std::ofstream out;
  if (!publish) out.open(argv[2], std::ios::binary);
  for (size_t i = 0; i < records.size(); ++i) {
    const Bytes& rec = records[i];
    bool done = false;
    for (const auto& c : codecs()) {
      if (rec.size() < 8 || fingerprint(rec) != c.hash) continue;
      Bytes enc;
      std::string name;
      if (!c.fn(rec, enc, name)) break;
      done = true;
      if (publish) {
        auto dot = name.find('.');
        lcm.publish("HHR_ECHO_" + name.substr(dot + 1), enc.data(), static_cast<unsigned>(enc.size()));
      } else {
        uint8_t len[4] = {uint8_t(enc.size() >> 24), uint8_t(enc.size() >> 16), uint8_t(enc.size() >> 8),
                          uint8_t(enc.size())};
        out.write(reinterpret_cast<char*>(len), 4);
        out.write(reinterpret_cast<char*>(enc.data()), static_cast<std::streamsize>(enc.size()));
      }
      break;
    }
    if (!done) {
      std::fprintf(stderr, "hhr-msg-echo: record %zu is not a valid hhr message\n", i);
      return 1;
    }
  }
  return 0;
}
