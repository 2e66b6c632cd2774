#pragma once
/// The real-time pipeline around a `FusionEngine`: device threads push samples into one
/// bounded queue (drop-oldest, counted); one fusion thread owns the engine, pops the samples
/// in arrival order and hands every set of served poses to a sink; the latest poses and the
/// counters can be read from any thread at any time (a copy under a short lock). The sink
/// runs on the fusion thread and must not block (copy, or queue to a writer thread).

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "hybridtrack/core/bounded_queue.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/fusion/engine.hpp"

namespace hybridtrack::fusion {

/// What the pipeline has done so far.
struct PipelineStats {
  std::uint64_t samples = 0;   ///< samples processed by the engine
  std::uint64_t dropped = 0;   ///< samples dropped because the queue was full
  std::uint64_t frames = 0;    ///< pose sets served
  /// Time from a sample's push to its poses leaving the engine (us): counts per bin of
  /// `kLatencyBinUs`, the last bin holding everything beyond.
  std::array<std::uint64_t, 256> latency_histogram{};
  static constexpr double kLatencyBinUs = 10.0;
  EngineStats engine;

  /// The p-th percentile (0 < p <= 100) of the latency from the histogram (upper bin edge, us).
  [[nodiscard]] double latency_percentile_us(double p) const;
};

class Pipeline {
 public:
  using Sink = std::function<void(std::span<const ToolPose>)>;
  /// Sees every sample on the fusion thread just before the engine consumes it, in the
  /// engine's order (for recording: a replay of these samples serves the same poses).
  using SampleTap = std::function<void(const Sample&)>;

  /// Takes the engine; `queue_capacity` samples may wait.
  Pipeline(FusionEngine engine, std::size_t queue_capacity, Sink sink);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  /// Sets the sample tap (call before `start`; it must not block, like the sink).
  void set_sample_tap(SampleTap tap) { tap_ = std::move(tap); }
  /// Starts the fusion thread.
  void start();
  /// From a device thread: queues a sample (false when one had to be dropped or after stop()).
  bool push(const Sample& sample);
  /// As `push`, but waits while the queue is full instead of dropping (for sessions that run
  /// as fast as possible, where every sample must be processed); false after stop().
  bool push_wait(const Sample& sample);
  /// No more samples: the fusion thread drains the queue, flushes the engine and ends.
  void stop();

  /// The newest pose of every tool (tool order; default ToolPoses before the first).
  [[nodiscard]] std::vector<ToolPose> latest() const;
  [[nodiscard]] PipelineStats stats() const;
  [[nodiscard]] const std::vector<ToolDefinition>& tools() const { return tools_; }

 private:
  struct Entry {
    Sample sample;
    std::chrono::steady_clock::time_point pushed;
  };
  void run();
  void publish(std::span<const ToolPose> poses, std::chrono::steady_clock::time_point pushed);

  FusionEngine engine_;
  std::vector<ToolDefinition> tools_;
  BoundedQueue<Entry> queue_;
  Sink sink_;
  SampleTap tap_;
  std::thread thread_;
  mutable std::mutex mutex_;
  std::vector<ToolPose> latest_;
  PipelineStats stats_;
};

}  // namespace hybridtrack::fusion
