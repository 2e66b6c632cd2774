#pragma once
/// An emulator (`FobEmulator`, `NdiEmulator`: anything with `serve(Transport&, stop)`)
/// serving one transport in a thread of its own until halted or destroyed.
#include <atomic>
#include <thread>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::testing {

template <class Emulator>
class ServedEmulator {
 public:
  ServedEmulator(Emulator& emulator, devices::Transport& transport)
      : thread_([this, &emulator, &transport] { result_ = emulator.serve(transport, stop_); }) {}
  ~ServedEmulator() { (void)halt(); }
  ServedEmulator(const ServedEmulator&) = delete;
  ServedEmulator& operator=(const ServedEmulator&) = delete;
  /// Stops serving; the result of `serve`.
  Result<void> halt() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    return result_;
  }

 private:
  std::atomic<bool> stop_{false};
  Result<void> result_;
  std::thread thread_;
};

}  // namespace hybridtrack::testing
