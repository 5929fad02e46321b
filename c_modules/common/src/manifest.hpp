// The log manifest (hhr::log_manifest_t, channel LOG_MANIFEST) that hhr-logger
// writes as the first event of every log: the rig config, the files it names
// (and the files those name: robots, calibrations, the simulated world), their
// seed lines, the project revision and the versions of what made the log.
// Built from the logger's own command line and working directory, so it is the
// same under hhr's runner and under the real procman's deputies.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <lcm/lcm_version.h>

#include "hhr/log_manifest_t.hpp"

namespace hhr {

constexpr size_t kManifestMaxFileBytes = 1 << 20;  // bigger files are named, not copied
constexpr size_t kManifestMaxFiles = 64;

inline bool is_regular_file(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

inline bool read_text(const std::string& p, std::string* out, size_t* size) {
  std::ifstream f(p, std::ios::binary);
  if (!f) return false;
  std::ostringstream ss;
  ss << f.rdbuf();
  *size = ss.str().size();
  *out = ss.str();
  return true;
}

// The first line a shell command prints, "" if it fails.
inline std::string command_output(const char* cmd) {
  std::string out;
  if (FILE* p = ::popen(cmd, "r")) {
    char buf[512];
    while (std::fgets(buf, sizeof buf, p)) out += buf;
    if (::pclose(p) != 0) return "";
  }
  return out;
}

// $VAR and ${VAR} from the environment (a procman exec string's variables).
inline std::string expand_env(const std::string& s) {
  static const std::regex var(R"(\$\{(\w+)\}|\$(\w+))");
  std::string out;
  auto it = std::sregex_iterator(s.begin(), s.end(), var);
  size_t last = 0;
  for (; it != std::sregex_iterator(); ++it) {
    out += s.substr(last, it->position() - last);
    std::string name = (*it)[1].matched ? (*it)[1].str() : (*it)[2].str();
    if (const char* v = std::getenv(name.c_str())) out += v;
    last = it->position() + it->length();
  }
  return out + s.substr(last);
}

inline std::string project_revision() {
  std::string rev = command_output("git rev-parse HEAD 2>/dev/null");
  while (!rev.empty() && (rev.back() == '\n' || rev.back() == '\r')) rev.pop_back();
  if (rev.empty()) {
    const char* env = std::getenv("HHR_REVISION");
    return env ? env : "unknown";
  }
  if (!command_output("git status --porcelain --untracked-files=no 2>/dev/null").empty()) rev += "+dirty";
  return rev;
}

inline std::string hhr_version() {
  std::string text;
  size_t n = 0;
  if (!read_text("py_modules/pyproject.toml", &text, &n)) return "unknown";
  std::smatch m;
  static const std::regex version(R"(\nversion\s*=\s*"([^"]+)\")");
  return std::regex_search(text, m, version) ? m[1].str() : "unknown";
}

// rig_config: the procman file given with --rig ("" for none); argv: the logger's command line.
inline log_manifest_t build_manifest(const std::string& rig_config, int argc, char** argv) {
  log_manifest_t m;
  timeval tv{};
  gettimeofday(&tv, nullptr);
  m.utime = static_cast<int64_t>(tv.tv_sec) * 1000000 + tv.tv_usec;
  m.rig_config_path = rig_config;
  if (!rig_config.empty()) {
    auto slash = rig_config.find_last_of('/');
    std::string base = rig_config.substr(slash == std::string::npos ? 0 : slash + 1);
    m.rig = base.substr(0, base.find('.'));
    size_t n = 0;
    if (!read_text(rig_config, &m.rig_config, &n)) m.rig_config = "(could not read " + rig_config + ")";
  } else if (const char* rig = std::getenv("HHR_RIG")) {
    m.rig = rig;
  }
  m.revision = project_revision();
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  m.host = host;
  for (int i = 0; i < argc; ++i) m.command_line += (i ? " " : "") + std::string(argv[i]);

  // The files the rig config names, then the ones those name (robot, calibration, world, ...).
  static const std::regex path_re(R"([A-Za-z0-9_./-]+\.(toml|json|yaml|yml|csv|txt|npz))");
  static const std::regex seed_re(R"((^|\n)\s*(seed\s*=\s*[^\n#]*))");
  std::set<std::string> seen;
  std::vector<std::string> queue;
  auto scan = [&](const std::string& text, const std::string& dir) {
    std::string t = expand_env(text);
    for (auto it = std::sregex_iterator(t.begin(), t.end(), path_re); it != std::sregex_iterator(); ++it) {
      std::string p = it->str();
      std::string cand = is_regular_file(p) ? p : (!dir.empty() && is_regular_file(dir + "/" + p) ? dir + "/" + p : "");
      if (!cand.empty() && seen.insert(cand).second && seen.size() <= kManifestMaxFiles) queue.push_back(cand);
    }
  };
  scan(m.rig_config, "");
  for (size_t k = 0; k < queue.size(); ++k) {
    std::string text;
    size_t n = 0;
    if (!read_text(queue[k], &text, &n)) continue;
    if (n > kManifestMaxFileBytes) {
      text = "(not recorded: " + std::to_string(n) + " bytes)";
    } else {
      auto slash = queue[k].find_last_of('/');
      scan(text, slash == std::string::npos ? "" : queue[k].substr(0, slash));
      for (auto it = std::sregex_iterator(text.begin(), text.end(), seed_re); it != std::sregex_iterator(); ++it)
        m.seeds += (m.seeds.empty() ? "" : "; ") + queue[k] + ": " + (*it)[2].str();
    }
    m.file_path.push_back(queue[k]);
    m.file_text.push_back(text);
  }
  m.n_files = static_cast<int32_t>(m.file_path.size());

  utsname un{};
  uname(&un);
  const std::pair<std::string, std::string> versions[] = {
      {"hhr", hhr_version()},
      {"lcm", std::to_string(LCM_VERSION_MAJOR) + "." + std::to_string(LCM_VERSION_MINOR) + "." +
                  std::to_string(LCM_VERSION_PATCH)},
      {"compiler", __VERSION__},
      {"kernel", std::string(un.sysname) + " " + un.release},
  };
  for (const auto& [k, v] : versions) {
    m.version_name.push_back(k);
    m.version_value.push_back(v);
  }
  m.n_versions = static_cast<int32_t>(m.version_name.size());
  return m;
}

}  // namespace hhr
