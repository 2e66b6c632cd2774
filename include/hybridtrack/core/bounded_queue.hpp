#pragma once
/// A bounded multi-producer, single-consumer queue for device samples: fixed capacity set at
/// construction (no allocation afterwards); when full, the OLDEST entry is dropped and
/// counted, so a stalled consumer never blocks a device thread and the newest data wins.
/// `push_wait` is the lossless variant for producers that may be slowed down (a run or a
/// replay going as fast as possible, where every entry must be kept).

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <vector>

namespace hybridtrack {

template <typename T>
class BoundedQueue {
 public:
  /// `capacity` >= 1 entries.
  explicit BoundedQueue(std::size_t capacity) : ring_(capacity > 0 ? capacity : 1) {}

  /// Adds `value`; false when the queue was full and its oldest entry was dropped for it, or
  /// when the queue is closed (then `value` is not added).
  bool push(const T& value) {
    bool kept_all = true;
    {
      std::lock_guard lock(mutex_);
      if (closed_) return false;
      if (size_ == ring_.size()) {
        head_ = (head_ + 1) % ring_.size();
        --size_;
        ++dropped_;
        kept_all = false;
      }
      ring_[(head_ + size_) % ring_.size()] = value;
      ++size_;
    }
    ready_.notify_one();
    return kept_all;
  }

  /// Adds `value`, waiting while the queue is full (never drops); false when the queue is
  /// closed (then `value` is not added).
  bool push_wait(const T& value) {
    {
      std::unique_lock lock(mutex_);
      space_.wait(lock, [&] { return size_ < ring_.size() || closed_; });
      if (closed_) return false;
      ring_[(head_ + size_) % ring_.size()] = value;
      ++size_;
    }
    ready_.notify_one();
    return true;
  }

  /// Takes the oldest entry, waiting up to `timeout` for one; false on timeout or when the
  /// queue is closed and empty.
  template <typename Rep, typename Period>
  bool pop(T& out, std::chrono::duration<Rep, Period> timeout) {
    std::unique_lock lock(mutex_);
    if (!ready_.wait_for(lock, timeout, [&] { return size_ > 0 || closed_; })) return false;
    if (size_ == 0) return false;
    out = ring_[head_];
    head_ = (head_ + 1) % ring_.size();
    --size_;
    lock.unlock();
    space_.notify_one();
    return true;
  }

  /// No more pushes; the consumer drains what is left.
  void close() {
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
    }
    ready_.notify_all();
    space_.notify_all();
  }

  [[nodiscard]] bool closed() const {
    std::lock_guard lock(mutex_);
    return closed_;
  }
  /// Entries dropped because the queue was full.
  [[nodiscard]] std::uint64_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }
  [[nodiscard]] std::size_t capacity() const { return ring_.size(); }

 private:
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::condition_variable space_;
  std::vector<T> ring_;
  std::size_t head_ = 0, size_ = 0;
  std::uint64_t dropped_ = 0;
  bool closed_ = false;
};

}  // namespace hybridtrack
