#pragma once
/// The queue that carries modem-line, break and baud events from one end of a pty pair to
/// the other, and the registry that lets `SerialTransport::open(slave path)` find it.

#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::devices::detail {

/// Thread-safe FIFO of line events, keeping the latest `kCapacity`.
class LineChannel {
 public:
  static constexpr std::size_t kCapacity = 4096;

  void push(LineEvent event);
  [[nodiscard]] std::vector<LineEvent> take_all();

 private:
  std::mutex mutex_;
  std::deque<LineEvent> events_;
};

/// Both directions of one pty pair.
struct PtyChannels {
  std::shared_ptr<LineChannel> to_device = std::make_shared<LineChannel>();  ///< slave side -> master side
  std::shared_ptr<LineChannel> to_host = std::make_shared<LineChannel>();    ///< master side -> slave side
};

/// Makes `channels` findable under `slave_path` while it lives.
void register_pty(const std::string& slave_path, const std::shared_ptr<PtyChannels>& channels);
/// Forgets `slave_path` if it still names `channels`.
void unregister_pty(const std::string& slave_path, const PtyChannels* channels) noexcept;
/// The channels of the live pty pair whose slave is `path` (after resolving links), or null.
[[nodiscard]] std::shared_ptr<PtyChannels> find_pty(const std::string& path);

}  // namespace hybridtrack::devices::detail
