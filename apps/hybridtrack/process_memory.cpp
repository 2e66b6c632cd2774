#include "process_memory.hpp"

#include <fstream>
#include <sstream>
#include <string>

namespace hybridtrack::app {

std::optional<ProcessMemory> process_memory() {
  std::ifstream in("/proc/self/status");
  if (!in) return std::nullopt;
  ProcessMemory m;
  bool rss = false, peak = false;
  std::string line;
  while (std::getline(in, line)) {
    // "VmRSS:     17296 kB"
    std::istringstream fields(line);
    std::string key;
    double kib = 0.0;
    if (!(fields >> key >> kib)) continue;
    if (key == "VmRSS:") {
      m.rss_mib = kib / 1024.0;
      rss = true;
    } else if (key == "VmHWM:") {
      m.peak_rss_mib = kib / 1024.0;
      peak = true;
    }
  }
  if (!rss || !peak) return std::nullopt;
  return m;
}

}  // namespace hybridtrack::app
