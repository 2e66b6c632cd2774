// `hybridtrack emulate fob|ndi-polaris|ndi-aurora`: a tracker that is not there. It opens a
// pseudo-terminal (or, for NDI, a TCP port) and answers a driver byte for byte as the device
// would, measuring the simulated world of a scenario: the EM device behind fob and ndi-aurora,
// the optical camera behind ndi-polaris. Faults can be scheduled (`--fault stall:2000@5`).
// `hybridtrack run --config` with a [devices] section naming the printed path then runs on it.
#include <fmt/core.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <expected>
#include <filesystem>
#include <memory>
#include <optional>
#include <exception>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "hybridtrack/emulators/emulator.hpp"
#include "hybridtrack/emulators/fob_emulator.hpp"
#include "hybridtrack/emulators/ndi_emulator.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/emulator_source.hpp"
#include "session_feed.hpp"

namespace hybridtrack::app {
namespace {

struct EmulateArgs {
  std::string device;
  std::string scenario = "or-case";
  std::optional<std::uint64_t> seed;
  std::string link;
  std::optional<std::uint16_t> tcp_port;
  std::string host = "127.0.0.1";
  std::vector<std::string> faults;
  std::optional<double> duration_s;
  std::optional<double> epoch_s;
  std::string serial;  ///< the serial number the device reports; empty: the emulator's default
};

/// A fault and the emulator time it is injected at.
struct ScheduledFault {
  devices::EmulatorFault fault;
  double at_s = 0.0;
  bool done = false;
};

/// "KIND[:N]@T": the fault and its time (s since the emulator started).
std::expected<ScheduledFault, std::string> parse_scheduled(const std::string& text) {
  const std::size_t at = text.rfind('@');
  if (at == std::string::npos) return std::unexpected(fmt::format("--fault '{}': expected KIND[:N]@SECONDS", text));
  auto fault = devices::parse_emulator_fault(std::string_view(text).substr(0, at));
  if (!fault) return std::unexpected("--" + fault.error().message);
  const std::string when = text.substr(at + 1);
  char* end = nullptr;
  errno = 0;
  const double t = std::strtod(when.c_str(), &end);
  if (when.empty() || end != when.c_str() + when.size() || errno != 0 || !std::isfinite(t) || t < 0.0) {
    return std::unexpected(fmt::format("--fault '{}': time '{}' is not a number of seconds >= 0", text, when));
  }
  return ScheduledFault{*fault, t, false};
}

/// Points `link` at `target`, replacing an older link (never a file that is not a link).
std::expected<void, std::string> make_link(const std::string& link, const std::string& target) {
  std::error_code ec;
  const auto status = std::filesystem::symlink_status(link, ec);
  if (!ec && std::filesystem::exists(status)) {
    if (!std::filesystem::is_symlink(status)) {
      return std::unexpected(fmt::format("--link {}: exists and is not a symbolic link; not replaced", link));
    }
    std::filesystem::remove(link, ec);
  }
  std::filesystem::create_symlink(target, link, ec);
  if (ec) return std::unexpected(fmt::format("--link {}: cannot create: {}", link, ec.message()));
  return {};
}

int emulate(const EmulateArgs& a) {
  const bool fob = a.device == "fob";
  const bool aurora = a.device == "ndi-aurora";
  if (fob && a.tcp_port) {
    fmt::print(stderr, "error: --tcp: the Flock of Birds has no TCP interface (only ndi-polaris and ndi-aurora)\n");
    return kExitUsage;
  }
  std::vector<ScheduledFault> schedule;
  for (const std::string& text : a.faults) {
    auto f = parse_scheduled(text);
    if (!f) {
      fmt::print(stderr, "error: {}\n", f.error());
      return kExitUsage;
    }
    schedule.push_back(*f);
  }

  // The world the device measures.
  auto scene = sim::load_scenario(a.scenario);
  if (!scene) {
    fmt::print(stderr, "error: --scenario: {}\n", scene.error().message);
    return kExitInputError;
  }
  scene->seed = a.seed ? *a.seed : scene->seed + 1;
  auto world = sim::SimulatedWorld::create(std::move(*scene));
  if (!world) {
    fmt::print(stderr, "error: {}\n", world.error().message);
    return kExitInputError;
  }
  auto source = simdevices::SimEmulatorSource::create(std::make_unique<sim::SimulatedWorld>(std::move(*world)),
                                                      fob || aurora ? Source::Em : Source::Optical);
  if (!source) {
    fmt::print(stderr, "error: {}\n", source.error().message);
    return kExitInputError;
  }
  const double utc_now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  if (a.epoch_s) (*source)->set_time_offset(utc_now - *a.epoch_s);

  // The emulator.
  std::unique_ptr<devices::FobEmulator> fob_emulator;
  std::unique_ptr<devices::NdiEmulator> ndi_emulator;
  if (fob) {
    devices::FobEmulatorOptions options;
    if (!a.serial.empty()) {
      unsigned long n = 0;
      std::size_t used = 0;
      try {
        n = std::stoul(a.serial, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != a.serial.size() || n < 1 || n > 65535) {
        fmt::print(stderr, "error: --serial {}: a Flock of Birds' serial number is a number from 1 to 65535\n",
                   a.serial);
        return kExitUsage;
      }
      options.serial_number = static_cast<std::uint16_t>(n);
    }
    fob_emulator = std::make_unique<devices::FobEmulator>(**source, options);
  } else {
    devices::NdiEmulatorOptions options;
    options.kind = aurora ? devices::NdiDeviceKind::Aurora : devices::NdiDeviceKind::Polaris;
    if (!a.serial.empty()) {
      if (a.serial.find_first_of("\r\n") != std::string::npos) {
        fmt::print(stderr, "error: --serial: must be one line\n");
        return kExitUsage;
      }
      options.version = fmt::format("{} emulator\nNDI S/N: {}\nhybridtrack NDI Combined API emulator 1.0",
                                    aurora ? "Aurora" : "Polaris", a.serial);
    }
    options.line_events = false;  // the driver is another process: a pty cannot carry its baud changes
    ndi_emulator = std::make_unique<devices::NdiEmulator>(**source, options);
  }
  const auto serve = [&](devices::Transport& t, const std::atomic<bool>& stop) {
    return fob ? fob_emulator->serve(t, stop) : ndi_emulator->serve(t, stop);
  };
  const auto inject = [&](const devices::EmulatorFault& f) {
    return fob ? fob_emulator->inject(f) : ndi_emulator->inject(f);
  };
  const auto counts = [&] { return fob ? fob_emulator->counts() : ndi_emulator->counts(); };
  for (const ScheduledFault& f : schedule) {
    if (fob && f.fault.kind == devices::EmulatorFaultKind::BadCrc) {
      fmt::print(stderr, "error: --fault bad-crc: the Flock of Birds protocol has no CRC\n");
      return kExitUsage;
    }
  }

  // The link: a pty (the path is printed, and linked), or a TCP port.
  std::optional<devices::PtyPair> pty;
  std::optional<devices::TcpListener> listener;
  if (a.tcp_port) {
    auto l = devices::TcpListener::listen(a.host, *a.tcp_port);
    if (!l) {
      fmt::print(stderr, "error: --tcp: {}\n", l.error().message);
      return kExitInputError;
    }
    listener.emplace(std::move(*l));
    fmt::print("{} emulator ({}, {} sensors) listening on {}:{}\n", a.device, a.scenario, (*source)->sensor_count(),
               a.host, listener->port());
    if (!a.host.starts_with("127.")) {
      fmt::print(stderr, "warning: --host {}: not a loopback address; the emulator answers anyone who connects\n",
                 a.host);
    }
  } else {
    auto p = devices::PtyPair::open();
    if (!p) {
      fmt::print(stderr, "error: {}\n", p.error().message);
      return kExitInputError;
    }
    pty.emplace(std::move(*p));
    if (!a.link.empty()) {
      if (auto l = make_link(a.link, pty->slave_path()); !l) {
        fmt::print(stderr, "error: {}\n", l.error());
        return kExitInputError;
      }
    }
    fmt::print("{} emulator ({}, {} sensors) on {}{}\n", a.device, a.scenario, (*source)->sensor_count(),
               pty->slave_path(), a.link.empty() ? "" : " (linked from " + a.link + ")");
  }
  std::fflush(stdout);

  // Serve until Ctrl-C, SIGTERM or --duration; inject the faults on schedule.
  StopSignal stop_signal;
  std::atomic<bool> stop{false};
  std::atomic<bool> failed{false};
  std::string failure;
  std::thread server([&] {
    if (pty) {
      if (auto r = serve(pty->device(), stop); !r) {
        failure = r.error().message;
        failed.store(true);
      }
      return;
    }
    while (!stop.load()) {  // TCP: one client at a time, the next after it leaves
      auto client = listener->accept(std::chrono::milliseconds(100));
      if (!client) {
        failure = client.error().message;
        failed.store(true);
        return;
      }
      if (*client == nullptr) continue;
      fmt::print("client {} connected\n", (*client)->name());
      std::fflush(stdout);
      if (auto r = serve(**client, stop); !r) fmt::print("client {}: {}\n", (*client)->name(), r.error().message);
      std::fflush(stdout);
    }
  });
  const auto start = std::chrono::steady_clock::now();
  while (!stop_signal.requested() && !failed.load()) {
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (a.duration_s && t >= *a.duration_s) break;
    for (ScheduledFault& f : schedule) {
      if (f.done || t < f.at_s) continue;
      f.done = true;
      if (auto r = inject(f.fault); !r) {
        fmt::print(stderr, "warning: fault {}: {}\n", devices::to_string(f.fault.kind), r.error().message);
      } else {
        fmt::print("t = {:.2f} s: fault {}\n", t, devices::to_string(f.fault.kind));
        std::fflush(stdout);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  stop.store(true);
  server.join();
  if (pty && !a.link.empty()) {
    std::error_code ec;
    std::filesystem::remove(a.link, ec);
  }
  const devices::EmulatorCounts c = counts();
  fmt::print("{} emulator: {} commands, {} refused, {} frames, {} bytes sent, {} dropped, {} corrupted replies, "
             "{} resets\n",
             a.device, c.commands, c.bad_commands, c.frames, c.bytes_sent, c.bytes_dropped, c.corrupted_replies,
             c.resets);
  if (failed.load()) {
    fmt::print(stderr, "error: {}\n", failure);
    return kExitInputError;
  }
  return kExitOk;
}

}  // namespace

void add_emulate_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<EmulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "emulate", "Emulate a Flock of Birds or an NDI tracker on a pty (or TCP), measuring a simulated scenario");
  cmd->add_option("device", args->device, "Device to emulate")
      ->required()
      ->check(CLI::IsMember({"fob", "ndi-polaris", "ndi-aurora"}));
  cmd->add_option("--scenario", args->scenario, "Built-in scenario or scene file the device measures")
      ->default_val("or-case");
  cmd->add_option("--seed", args->seed, "Noise seed (default: the scene's seed + 1, as hybridtrack run)");
  cmd->add_option("--link", args->link, "Also make PATH a symbolic link to the pty (removed at exit)");
  cmd->add_option("--tcp", args->tcp_port, "NDI: listen on this TCP port instead of a pty (0: any free port)")
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--host", args->host, "Address to listen on with --tcp")->default_val("127.0.0.1");
  cmd->add_option("--fault", args->faults,
                  "Inject KIND[:N]@T at T s: drop-bytes:N, bad-crc:N (NDI), garbage:N, stall:MS, unplug:MS (repeatable)");
  cmd->add_option("--duration", args->duration_s, "Stop after S seconds")->check(positive_number());
  cmd->add_option("--serial", args->serial,
                  "Serial number the device reports (fob: 1-65535, default 1001; NDI: the VER reply's S/N, default "
                  "P9-00001 / A9-00001)");
  cmd->add_option("--epoch", args->epoch_s,
                  "UTC time (s) that is scene time 0, to share one scene clock between emulators (default: now)");
  cmd->callback([args, &exit_code] { exit_code = emulate(*args); });
}

}  // namespace hybridtrack::app
