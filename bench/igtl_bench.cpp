// Cost of the OpenIGTLink server on loopback: how many messages it delivers per second to 1
// and to 8 clients, and the latency from a pose set's `publish` (the fusion thread's hand-
// over) to the last byte of its TRANSFORM arriving at a client.
//
//   BM_ServerThroughput/<clients>  publish pose sets of 2 tools (all Ok) as fast as the loop
//                                  goes; the clients (one poll thread) read and count
//                                  whole messages. Counters: delivered_per_s (messages read by
//                                  all clients per second of wall time), dropped (messages the
//                                  server dropped from full client queues: publishing here is
//                                  faster than any client can read, so drops are expected and
//                                  show the queues bound memory instead of blocking).
//   BM_ServerLatency/<clients>     publish a pose set of 2 tools at 144 Hz (the EM rate) for
//                                  1440 sets (10 s); each pose is stamped with the steady
//                                  clock, each client takes now minus the stamp of every
//                                  TRANSFORM it reads. Counters: latency p50 / p99 / max (us)
//                                  over all clients' TRANSFORMs, received share.
//
// Clients are plain sockets, all read by one thread with poll(), decoding headers with
// hybridtrack::igtl::decode_header (the libopenigtlink client classes cost more than the
// server being measured; 8 reader threads on 2 cores would measure the scheduler).
// Run: ./build/release/bench/igtl_bench
#include <arpa/inet.h>
#include <benchmark/benchmark.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "hybridtrack/core/tool_pose.hpp"
#include "hybridtrack/igtl/server.hpp"
#include "hybridtrack/igtl/wire.hpp"

namespace {

using namespace hybridtrack;
using Clock = std::chrono::steady_clock;

double steady_s() {
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}

/// N loopback clients read by one thread with poll(): on a 2-core machine, 8 reader threads
/// would measure the scheduler rather than the server. Each client's bytes are cut into
/// whole messages; a TRANSFORM's latency is taken when its last byte has been read.
class Readers {
 public:
  Readers(std::uint16_t port, int count) {
    for (int c = 0; c < count; ++c) {
      const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_port = htons(port);
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
        ::close(fd);
        continue;
      }
      const int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      clients_.push_back(Client{fd, {}, 0});
      clients_.back().buffer.resize(1 << 20);
    }
    latencies_.reserve(1 << 20);
    thread_ = std::thread([this] { loop(); });
  }
  ~Readers() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
    for (const Client& c : clients_) ::close(c.fd);
  }
  [[nodiscard]] std::size_t connected() const { return clients_.size(); }
  [[nodiscard]] std::uint64_t messages() const { return messages_.load(); }
  [[nodiscard]] std::vector<double> latencies() {
    std::lock_guard lock(mutex_);
    return latencies_;
  }

 private:
  struct Client {
    int fd;
    std::vector<std::uint8_t> buffer;
    std::size_t filled;
  };
  /// Cuts the whole messages off the front of `c`'s buffer.
  void consume(Client& c, double now) {
    std::size_t at = 0;
    while (c.filled - at >= igtl::kHeaderBytes) {
      const std::span<const std::uint8_t, igtl::kHeaderBytes> head(c.buffer.data() + at, igtl::kHeaderBytes);
      auto h = igtl::decode_header(head);
      if (!h) {
        at = c.filled;  // cannot happen with this server; drop the bytes
        break;
      }
      const std::size_t whole = igtl::kHeaderBytes + h->body_size;
      if (c.filled - at < whole) break;
      if (h->type == "TRANSFORM") {
        std::lock_guard lock(mutex_);
        latencies_.push_back(now - igtl::from_igtl_timestamp(h->timestamp));
      }
      messages_.fetch_add(1, std::memory_order_relaxed);
      at += whole;
    }
    std::copy(c.buffer.begin() + static_cast<std::ptrdiff_t>(at),
              c.buffer.begin() + static_cast<std::ptrdiff_t>(c.filled), c.buffer.begin());
    c.filled -= at;
  }
  void loop() {
    std::vector<pollfd> fds;
    fds.reserve(clients_.size());
    for (const Client& c : clients_) fds.push_back(pollfd{c.fd, POLLIN, 0});
    while (!stop_.load()) {
      if (::poll(fds.data(), fds.size(), 50) <= 0) continue;
      for (std::size_t i = 0; i < fds.size(); ++i) {
        if ((fds[i].revents & POLLIN) == 0) continue;
        Client& c = clients_[i];
        const ssize_t got = ::recv(c.fd, c.buffer.data() + c.filled, c.buffer.size() - c.filled, MSG_DONTWAIT);
        if (got <= 0) continue;
        c.filled += static_cast<std::size_t>(got);
        consume(c, steady_s());
      }
    }
  }
  std::vector<Client> clients_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> messages_{0};
  std::mutex mutex_;
  std::vector<double> latencies_;
  std::thread thread_;
};

/// A server for 2 tools on a free port.
std::unique_ptr<igtl::Server> make_server() {
  igtl::ServerOptions o;
  o.port = 0;
  o.device_names = {"StylusToReference", "ReferenceToTracker"};
  auto s = igtl::Server::start(o);
  return s ? std::move(*s) : nullptr;
}

std::array<ToolPose, 2> pose_set(double t) {
  std::array<ToolPose, 2> set{};
  for (std::uint32_t k = 0; k < 2; ++k) {
    set[k].tool = k;
    set[k].t_s = t;
    set[k].T_ref_tool =
        *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(10.0 * k, 20.0, 30.0 + t));
    set[k].source = Source::Optical;
    set[k].status = TrackingStatus::Ok;
    set[k].error_bound_mm = 0.3;
    set[k].age_s = 0.0;
  }
  return set;
}

void BM_ServerThroughput(benchmark::State& state) {
  auto server = make_server();
  if (!server) {
    state.SkipWithError("server did not start");
    return;
  }
  auto readers = std::make_unique<Readers>(server->port(), static_cast<int>(state.range(0)));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // connections accepted
  const std::uint64_t before = readers->messages();
  const auto start = Clock::now();
  for (auto _ : state) {
    const auto set = pose_set(steady_s());
    benchmark::DoNotOptimize(server->publish(set));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the queues drain
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  const std::uint64_t after = readers->messages();
  const igtl::ServerStats stats = server->stats();
  state.counters["delivered_per_s"] = static_cast<double>(after - before) / wall;
  state.counters["dropped"] = static_cast<double>(stats.messages_dropped);
  state.counters["sets_dropped"] = static_cast<double>(stats.frames_dropped);
  state.SetItemsProcessed(state.iterations());
  readers.reset();
  server->stop();
}
BENCHMARK(BM_ServerThroughput)->Arg(1)->Arg(8)->UseRealTime()->Unit(benchmark::kMicrosecond);

void BM_ServerLatency(benchmark::State& state) {
  auto server = make_server();
  if (!server) {
    state.SkipWithError("server did not start");
    return;
  }
  auto readers = std::make_unique<Readers>(server->port(), static_cast<int>(state.range(0)));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / 144.0));
  auto due = Clock::now();
  std::int64_t sets = 0;
  for (auto _ : state) {
    due += period;
    std::this_thread::sleep_until(due);
    const auto set = pose_set(steady_s());
    benchmark::DoNotOptimize(server->publish(set));
    ++sets;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  std::vector<double> all = readers->latencies();
  std::sort(all.begin(), all.end());
  const auto at = [&](double p) {
    return all.empty()
               ? 0.0
               : 1e6 * all[std::min(all.size() - 1, static_cast<std::size_t>(p * static_cast<double>(all.size())))];
  };
  state.counters["p50_us"] = at(0.50);
  state.counters["p99_us"] = at(0.99);
  state.counters["max_us"] = all.empty() ? 0.0 : 1e6 * all.back();
  state.counters["received_share"] = static_cast<double>(all.size()) / static_cast<double>(2 * sets * state.range(0));
  readers.reset();
  server->stop();
}
BENCHMARK(BM_ServerLatency)->Arg(1)->Arg(8)->Iterations(1440)->UseRealTime()->Unit(benchmark::kMicrosecond);

/// Packing one pose set's messages as the server does per client: a TRANSFORM, a 2-tool
/// TDATA and a STATUS, into a reused buffer (bytes per second: the wire size).
void BM_PackTransform(benchmark::State& state) {
  std::vector<std::uint8_t> out;
  out.reserve(1024);
  const hybridtrack::Pose T =
      *hybridtrack::Pose::from_rotation_vector(Eigen::Vector3d(0.0, 0.3, 0.0), Eigen::Vector3d(10.0, -20.0, 1500.0));
  for (auto _ : state) {
    out.clear();
    hybridtrack::igtl::append_transform(out, "StylusToTracker", 123456789ULL, T);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * out.size()));
}
BENCHMARK(BM_PackTransform);

void BM_PackTdata(benchmark::State& state) {
  std::vector<std::uint8_t> out;
  out.reserve(1024);
  const hybridtrack::Pose T =
      *hybridtrack::Pose::from_rotation_vector(Eigen::Vector3d(0.0, 0.3, 0.0), Eigen::Vector3d(10.0, -20.0, 1500.0));
  const std::array<hybridtrack::igtl::TrackingElement, 2> elements{{{"StylusToTracker", T}, {"ReferenceToTracker", T}}};
  for (auto _ : state) {
    out.clear();
    hybridtrack::igtl::append_tdata(out, "Tracker", 123456789ULL, elements);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * out.size()));
}
BENCHMARK(BM_PackTdata);

void BM_PackStatus(benchmark::State& state) {
  std::vector<std::uint8_t> out;
  out.reserve(1024);
  for (auto _ : state) {
    out.clear();
    hybridtrack::igtl::append_status(out, "Stylus", 123456789ULL, hybridtrack::igtl::status_code_of(hybridtrack::TrackingStatus::Ok), 0, "", "OK optical");
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * out.size()));
}
BENCHMARK(BM_PackStatus);

}  // namespace
