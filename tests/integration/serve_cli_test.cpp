// End-to-end tests of hybridtrack as a tracking server and recorder: `hybridtrack run` on a
// free port with the simulated default, clients written with libopenigtlink, the poses they
// receive checked against what the engine served (the run's poses CSV); recording, replay
// and a kill -9 during a recording; replay of a real PLUS recording.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "background_process.hpp"
#include "cli_runner.hpp"
#include "hybridtrack/igtl/wire.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/recording.hpp"
#include "igtl/test_client.hpp"

namespace {

using hybridtrack::igtl::from_igtl_timestamp;
using hybridtrack::igtl::testing::LibClient;
using hybridtrack::igtl::testing::RawClient;
using hybridtrack::igtl::testing::Received;
using hybridtrack::testing::Background;
using hybridtrack::testing::Cli;
using ::testing::HasSubstr;
using hybridtrack::testing::CliResult;
using hybridtrack::testing::cache_dir;
using hybridtrack::testing::run;
using Clock = std::chrono::steady_clock;

/// One row of the run's poses CSV.
struct CsvPose {
  double t = 0.0;
  std::string tool, status;
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
};

std::vector<CsvPose> read_poses_csv(const std::string& text) {
  std::vector<CsvPose> rows;
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    if (cells.size() < 11) continue;
    CsvPose r;
    r.t = std::stod(cells[0]);
    r.tool = cells[1];
    r.status = cells[3];
    r.p = Eigen::Vector3d(std::stod(cells[4]), std::stod(cells[5]), std::stod(cells[6]));
    r.q = Eigen::Quaterniond(std::stod(cells[7]), std::stod(cells[8]), std::stod(cells[9]), std::stod(cells[10]));
    rows.push_back(r);
  }
  return rows;
}

/// Receives until a message of `type` (others skipped); nullopt when none comes in time.
std::optional<Received> receive_type(LibClient& client, const std::string& type) {
  auto got = client.receive_until([&](const Received& r) { return r.type == type; }, 20000);
  if (!got) return std::nullopt;
  return got->back();
}

class ServeCli : public Cli {
 protected:
  std::string config(const std::string& extra = "") const {
    write("run.toml", "[calibration]\ncache_dir = \"" + cache_dir() + "\"\n[server]\nport = 0\n" + extra);
    return path("run.toml");
  }
};

TEST_F(ServeCli, ClientsReceiveWhatTheEngineServed) {
  Background live({"run", "--config", config(), "--duration", "6", "--view", "lines", "--poses-csv", path("poses.csv"),
                   "--summary-json", path("summary.json")},
                  path("run.log"));
  const int port = live.wait_for_port();
  ASSERT_GT(port, 0) << live.output();

  const auto p = static_cast<std::uint16_t>(port);
  LibClient passive, tracking;
  ASSERT_TRUE(passive.connect(p));
  ASSERT_TRUE(tracking.connect(p));
  // A garbage-sending client on the side: the others must not notice.
  RawClient rogue;
  ASSERT_TRUE(rogue.connect(p));
  ASSERT_TRUE(rogue.send(std::vector<std::uint8_t>(58, 'x')));

  // Passive: STATUS for every tool, then TRANSFORMs, every CRC checked.
  std::vector<Received> transforms;
  std::map<std::string, Received> statuses;
  for (int i = 0; i < 400; ++i) {
    std::optional<Received> m = passive.receive();
    ASSERT_TRUE(m) << "no message " << i << "\n" << live.output();
    EXPECT_TRUE(m->crc_ok) << m->type;
    if (m->type == "TRANSFORM") transforms.push_back(*m);
    if (m->type == "STATUS") statuses[m->device] = *m;
  }
  // A new client is told every tool's state at once.
  EXPECT_EQ(statuses.count("StylusToTracker"), 1u);
  EXPECT_EQ(statuses.count("ReferenceToTracker"), 1u);
  ASSERT_GT(transforms.size(), 100u);
  for (const Received& m : transforms) {
    EXPECT_TRUE(m.device == "StylusToTracker" || m.device == "ReferenceToTracker") << m.device;
  }

  // Tracking client: STT_TDATA gives RTS_TDATA and TDATA; STP_TDATA stops them; STT again resumes.
  ASSERT_TRUE(tracking.start_tdata(0));
  std::optional<Received> rts = receive_type(tracking, "RTS_TDATA");
  ASSERT_TRUE(rts);
  EXPECT_EQ(rts->rts_status, 0);
  std::optional<Received> tdata = receive_type(tracking, "TDATA");
  ASSERT_TRUE(tdata) << live.output();
  EXPECT_TRUE(tdata->crc_ok);
  EXPECT_FALSE(tdata->elements.empty());
  ASSERT_TRUE(tracking.stop_tdata());
  ASSERT_TRUE(receive_type(tracking, "RTS_TDATA"));
  // After the stop's answer, TRANSFORM and STATUS keep coming but TDATA does not.
  int tdata_after_stop = 0;
  for (int i = 0; i < 200; ++i) {
    std::optional<Received> m = tracking.receive();
    ASSERT_TRUE(m);
    if (m->type == "TDATA") ++tdata_after_stop;
  }
  EXPECT_EQ(tdata_after_stop, 0);
  ASSERT_TRUE(tracking.start_tdata(100));
  ASSERT_TRUE(receive_type(tracking, "TDATA"));

  EXPECT_EQ(live.wait(), 0) << live.output();

  // Every TRANSFORM received is an Ok pose the engine served at that time.
  const nlohmann::json summary = read_json("summary.json");
  const double utc_start = summary["utc_start_s"].get<double>();
  const std::vector<CsvPose> rows = read_poses_csv(read("poses.csv"));
  ASSERT_FALSE(rows.empty());
  // device -> t -> rows (two pose sets can share a time: an optical frame completing after
  // an EM cycle of the same instant).
  std::map<std::string, std::multimap<double, const CsvPose*>> by_time;
  for (const CsvPose& r : rows) by_time[r.tool + "ToTracker"].emplace(r.t, &r);
  int matched = 0;
  for (const Received& m : transforms) {
    const double t = from_igtl_timestamp(m.timestamp) - utc_start;
    const std::multimap<double, const CsvPose*>& series = by_time[m.device];
    const Eigen::Matrix3d R = m.matrix.topLeftCorner<3, 3>();
    const CsvPose* match = nullptr;
    // The CSV has microseconds, the header 2^-32 s.
    for (auto it = series.lower_bound(t - 2e-5); it != series.end() && it->first < t + 2e-5; ++it) {
      const CsvPose& r = *it->second;
      if ((m.matrix.topRightCorner<3, 1>() - r.p).norm() < 1e-3 &&
          (R - r.q.normalized().toRotationMatrix()).cwiseAbs().maxCoeff() < 1e-5) {
        match = &r;
      }
    }
    ASSERT_NE(match, nullptr) << m.device << " at t = " << t << ": no served pose of that time and value";
    EXPECT_EQ(match->status, "OK") << "a TRANSFORM was sent for a pose that was not Ok";
    ++matched;
  }
  EXPECT_EQ(matched, static_cast<int>(transforms.size()));
  EXPECT_GE(summary["server"]["bad_header"].get<int>(), 1) << "the rogue client's garbage was not noticed";
}

// Loopback is the default; another address is served only when asked for, with a warning,
// and no more than max_clients at once.
TEST_F(ServeCli, AnotherAddressThanLoopbackIsServedWithAWarningAndMaxClientsHolds) {
  const auto loopback = run("run --config " + config() + " --duration 0.5 --speed 0 --view none");
  ASSERT_EQ(loopback.exit_code, 0) << loopback.output;
  EXPECT_THAT(loopback.output, HasSubstr("OpenIGTLink: serving on 127.0.0.1:"));
  EXPECT_THAT(loopback.output, ::testing::Not(HasSubstr("no authentication")));

  Background live({"run", "--config", config("host = \"0.0.0.0\"\nmax_clients = 2\n"), "--duration", "4", "--view",
                   "none", "--summary-json", path("summary.json")},
                  path("run.log"));
  const int port = live.wait_for_port();
  ASSERT_GT(port, 0) << live.output();
  std::vector<RawClient> clients(4);
  for (RawClient& c : clients) ASSERT_TRUE(c.connect(static_cast<std::uint16_t>(port)));
  ASSERT_EQ(live.wait(), 0) << live.output();
  EXPECT_THAT(live.output(), HasSubstr("not a loopback address: OpenIGTLink has no authentication"));
  EXPECT_THAT(live.output(), HasSubstr("refused: 2 clients already (max_clients)"));
}

TEST_F(ServeCli, RecordingReplaysToTheSamePosesAndStatuses) {
  const CliResult rec = run("run --config " + config() + " --no-server --duration 6 --speed 0 --view none --record " +
                            path("session.igs.mha") + " --summary-json " + path("run.json"));
  ASSERT_EQ(rec.exit_code, 0) << rec.output;

  // The recording is a PLUS sequence file with the served transforms and their statuses.
  auto file = hybridtrack::io::read_sequence_file(path("session.igs.mha"));
  ASSERT_TRUE(file) << file.error().message;
  auto stylus = hybridtrack::io::extract_transform(*file, "StylusToTracker");
  ASSERT_TRUE(stylus) << stylus.error().message;
  EXPECT_GT(stylus->size(), 1000u);
  for (const auto& t : *stylus) EXPECT_TRUE(t.status_present);

  const CliResult same = run("replay " + path("session.igs.mha") + " --config " + config() +
                             " --speed 0 --summary-json " + path("same.json"));
  ASSERT_EQ(same.exit_code, 0) << same.output;
  const nlohmann::json s = read_json("same.json");
  EXPECT_EQ(s["served_sets"], s["recorded_sets"]) << s.dump();
  EXPECT_EQ(s["compared_sets"], s["recorded_sets"]) << s.dump();
  EXPECT_EQ(s["status_differs"].get<int>(), 0) << s.dump();
  EXPECT_EQ(s["source_differs"].get<int>(), 0) << s.dump();
  EXPECT_LT(s["max_position_difference_mm"].get<double>(), 1e-6) << s.dump();
  EXPECT_EQ(s["dropped"].get<int>(), 0);

  // Another fusion setting on the same samples gives other poses: the comparison can fail.
  const CliResult other = run("replay " + path("session.igs.mha") + " --config " + config() +
                              " --speed 0 --mode arbitration --summary-json " + path("other.json"));
  ASSERT_EQ(other.exit_code, 0) << other.output;
  const nlohmann::json o = read_json("other.json");
  EXPECT_GT(o["status_differs"].get<int>() + o["source_differs"].get<int>(), 0) << o.dump();
}

TEST_F(ServeCli, ARepeatedReplaySoaksThePipelineWithoutGrowingMemory) {
  const CliResult rec = run("run --config " + config() + " --no-server --duration 20 --speed 0 --view none --record " +
                            path("session.igs.mha"));
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  const CliResult soak = run("replay " + path("session.igs.mha") + " --config " + config() +
                             " --speed 0 --repeat 5 --serve --igtl-port 0 --record " + path("soak.igs.mha") +
                             " --summary-json " + path("soak.json"));
  ASSERT_EQ(soak.exit_code, 0) << soak.output;
  const nlohmann::json s = read_json("soak.json");
  EXPECT_EQ(s["repeat"], 5);
  EXPECT_EQ(s["dropped"].get<int>(), 0);
  // The first pass is the recording again, pose for pose.
  EXPECT_EQ(s["compared_sets"], s["recorded_sets"]) << s.dump();
  EXPECT_EQ(s["status_differs"].get<int>(), 0) << s.dump();
  EXPECT_LT(s["max_position_difference_mm"].get<double>(), 1e-6) << s.dump();
  // Every pass serves the recording's pose sets. After the jump back to the start (a second
  // without samples, the stylus elsewhere) the EM-optical residual has changed: the engine
  // flags registration drift and the stylus is UNCERTAIN for a few seconds (3.4 s of the
  // 20 s measured, since the calibration is measured from the devices' samples), so passes
  // 2-5 have a lower Ok share than the first, and the same share as each other.
  EXPECT_EQ(s["served_sets"].get<int>(), 5 * s["recorded_sets"].get<int>()) << s.dump();
  for (const char* tool : {"Stylus", "Reference"}) {
    const auto& shares = s["tools"][tool]["ok_share_per_pass"];
    ASSERT_EQ(shares.size(), 5u) << s.dump();
    EXPECT_GT(shares[1].get<double>(), shares[0].get<double>() - 0.2) << tool;
    for (std::size_t p = 2; p < 5; ++p) {
      EXPECT_NEAR(shares[p].get<double>(), shares[1].get<double>(), 0.005) << tool << " pass " << p + 1;
    }
  }
  // The new recording holds all five passes, in time order.
  auto again = hybridtrack::io::read_recording(path("soak.igs.mha"));
  ASSERT_TRUE(again) << again.error().message;
  EXPECT_EQ(again->pose_set_count(), s["served_sets"].get<std::size_t>());
  double last = -1.0;
  std::size_t backwards = 0;
  for (const auto& e : again->events) {
    if (e.t_s < last - 0.1) ++backwards;
    last = e.t_s;
  }
  EXPECT_EQ(backwards, 0u);
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  // Memory is flat once warm (sanitizers keep freed memory in quarantine: not measured there).
  const double growth = s["memory"]["rss_end_mib"].get<double>() - s["memory"]["rss_after_first_pass_mib"].get<double>();
  EXPECT_LT(growth, 4.0) << s["memory"].dump();
#endif
}

TEST_F(ServeCli, KillDuringRecordingLeavesALoadableFile) {
  Background live({"run", "--config", config(), "--no-server", "--view", "lines", "--record", path("killed.igs.mha")},
                  path("run.log"));
  // Wait for the devices to start (the first line of the live view), then record for 3 s.
  const auto until = Clock::now() + std::chrono::seconds(120);
  while (live.output().find("t = ") == std::string::npos && Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_NE(live.output().find("t = "), std::string::npos) << live.output();
  const auto started = Clock::now();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const double elapsed = std::chrono::duration<double>(Clock::now() - started).count();
  live.signal(SIGKILL);
  EXPECT_EQ(live.wait(), -1);

  auto recording = hybridtrack::io::read_recording(path("killed.igs.mha"));
  ASSERT_TRUE(recording) << recording.error().message;
  ASSERT_FALSE(recording->events.empty());
  // At most the last second is lost: the newest recorded sample is at most ~1 s older than
  // the simulated time at the kill (which is at least `elapsed`, real time at speed 1).
  const double newest = recording->events.back().t_s;
  EXPECT_GT(newest, elapsed - 1.0 - 0.25) << "newest recorded frame at " << newest << " s, killed after " << elapsed;
  // And a PLUS reader loads it.
  auto file = hybridtrack::io::read_sequence_file(path("killed.igs.mha"));
  ASSERT_TRUE(file) << file.error().message;
  EXPECT_TRUE(hybridtrack::io::extract_transform(*file, "StylusToTracker"));
}

TEST_F(ServeCli, ARealPlusRecordingIsReplayedAndServed) {
  const std::filesystem::path real = std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "pluslibdata" / "TestImages" /
                                     "EightLandmarkPointsTrackedForPhantomRegistration.igs.mha";
  if (!std::filesystem::exists(real)) GTEST_SKIP() << "no real data at " << real;
  Background replay(
      {"replay", real.string(), "--speed", "10", "--serve", "--igtl-port", "0", "--summary-json", path("replay.json")},
      path("replay.log"));
  const int port = replay.wait_for_port();
  ASSERT_GT(port, 0) << replay.output();
  LibClient client;
  ASSERT_TRUE(client.connect(static_cast<std::uint16_t>(port)));
  std::optional<Received> m = receive_type(client, "TRANSFORM");
  ASSERT_TRUE(m) << replay.output();
  EXPECT_TRUE(m->crc_ok);
  EXPECT_TRUE(m->device == "StylusToTracker" || m->device == "ReferenceToTracker") << m->device;
  EXPECT_EQ(replay.wait(), 0) << replay.output();
  const nlohmann::json s = read_json("replay.json");
  EXPECT_TRUE(s["imported"].get<bool>());
  EXPECT_EQ(s["samples"].get<int>() > 1000, true) << s.dump();
  EXPECT_GT(s["tools"]["Stylus"]["replayed_ok"].get<int>(), 0) << s.dump();
}

}  // namespace
