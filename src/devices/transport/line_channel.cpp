#include "line_channel.hpp"

#include <stdlib.h>

#include <map>

namespace hybridtrack::devices::detail {
namespace {

std::mutex& registry_mutex() {
  static std::mutex m;
  return m;
}

std::map<std::string, std::weak_ptr<PtyChannels>>& registry() {
  static std::map<std::string, std::weak_ptr<PtyChannels>> r;
  return r;
}

std::string resolved(const std::string& path) {
  char* real = ::realpath(path.c_str(), nullptr);
  if (real == nullptr) return path;
  std::string out(real);
  ::free(real);
  return out;
}

}  // namespace

void LineChannel::push(LineEvent event) {
  const std::lock_guard lock(mutex_);
  if (events_.size() == kCapacity) events_.pop_front();
  events_.push_back(event);
}

std::vector<LineEvent> LineChannel::take_all() {
  const std::lock_guard lock(mutex_);
  std::vector<LineEvent> out(events_.begin(), events_.end());
  events_.clear();
  return out;
}

void register_pty(const std::string& slave_path, const std::shared_ptr<PtyChannels>& channels) {
  const std::string key = resolved(slave_path);
  const std::lock_guard lock(registry_mutex());
  registry()[key] = channels;
}

void unregister_pty(const std::string& slave_path, const PtyChannels* channels) noexcept {
  try {
    const std::string key = resolved(slave_path);
    const std::lock_guard lock(registry_mutex());
    auto it = registry().find(key);
    if (it == registry().end()) return;
    const auto live = it->second.lock();
    if (live == nullptr || live.get() == channels) registry().erase(it);
  } catch (...) {
    // Allocation failure while resolving: the stale weak entry expires by itself.
  }
}

std::shared_ptr<PtyChannels> find_pty(const std::string& path) {
  const std::string key = resolved(path);
  const std::lock_guard lock(registry_mutex());
  auto it = registry().find(key);
  if (it == registry().end()) return nullptr;
  return it->second.lock();
}

}  // namespace hybridtrack::devices::detail
