#pragma once
// This process's memory as Linux reports it (/proc/self/status), for the run and replay
// summaries: a long session's resident set should stay flat once warm.

#include <optional>

namespace hybridtrack::app {

/// Resident set size now (`VmRSS`) and its peak so far (`VmHWM`), MiB; empty when /proc
/// cannot tell (not Linux).
struct ProcessMemory {
  double rss_mib = 0.0;
  double peak_rss_mib = 0.0;
};
[[nodiscard]] std::optional<ProcessMemory> process_memory();

}  // namespace hybridtrack::app
