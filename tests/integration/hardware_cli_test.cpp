// End-to-end tests of hybridtrack on emulated hardware: `hybridtrack emulate fob` (or
// `emulate ndi-aurora`) and `emulate ndi-polaris` as separate processes on ptys, sharing one
// scene clock, and `hybridtrack run` on them with no [simulation] anywhere in its
// configuration: the whole stack from serial bytes to served poses. The configuration, the
// tool files and the calibration are what the real-tracker workflow made with these devices:
// CTest fixtures run `scripts/emulated-hardware calibrate` (emulators on the or-case
// calibration session, `hybridtrack collect`, `hybridtrack calibrate-session`) once per EM
// tracker, and these tests run on the session folder it wrote (HYBRIDTRACK_EMULATED_DIR).
// Faults injected by the emulators (an unplugged Flock of Birds, bad NDI CRCs) must be
// reported, recovered from, and never served as Ok from the failed device.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "background_process.hpp"
#include "cli_runner.hpp"

namespace {

using hybridtrack::testing::Background;
using hybridtrack::testing::Cli;
using hybridtrack::testing::run;
using ::testing::HasSubstr;

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// `text` with every `from` replaced by `to`.
std::string replaced(std::string text, const std::string& from, const std::string& to) {
  for (std::size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
}

/// The session folder the calibration fixture wrote for EM tracker `em` ("fob", "ndi-aurora").
std::string session_dir(const std::string& em) {
  const char* dir = std::getenv("HYBRIDTRACK_EMULATED_DIR");
  return std::string(dir != nullptr ? dir : "/nonexistent") + "/" + em;
}

class Hardware : public Cli {
 protected:
  void SetUp() override {
    Cli::SetUp();
    for (const char* em : {"fob", "ndi-aurora"}) {
      ASSERT_TRUE(std::filesystem::exists(session_dir(em) + "/run.toml"))
          << "the emulated calibration fixture did not run: " << session_dir(em);
    }
  }

  /// Starts both emulators (extra arguments each; `em` the EM tracker) and writes the run
  /// configuration the calibration session made, with this test's pty links and absolute
  /// paths, as "hw.toml".
  void start_emulators(const std::vector<std::string>& fob_extra = {},
                       const std::vector<std::string>& ndi_extra = {}, const std::string& em = "fob") {
    char epoch_text[32];
    std::snprintf(epoch_text, sizeof epoch_text, "%.6f",
                  std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count());
    epoch_ = epoch_text;
    const std::string& epoch = epoch_;
    std::vector<std::string> fob_args{"emulate", em, "--link", path("fob"), "--epoch", epoch, "--duration", "120"};
    fob_args.insert(fob_args.end(), fob_extra.begin(), fob_extra.end());
    std::vector<std::string> ndi_args{"emulate", "ndi-polaris", "--link", path("ndi"), "--epoch", epoch,
                                      "--duration", "120"};
    ndi_args.insert(ndi_args.end(), ndi_extra.begin(), ndi_extra.end());
    fob_ = std::make_unique<Background>(fob_args, path("fob.log"));
    ndi_ = std::make_unique<Background>(ndi_args, path("ndi.log"));
    ASSERT_THAT(fob_->wait_for_line(em + " emulator"), HasSubstr("(linked from " + path("fob") + ")"))
        << fob_->output();
    ASSERT_THAT(ndi_->wait_for_line("ndi-polaris emulator"), HasSubstr("(linked from " + path("ndi") + ")"))
        << ndi_->output();

    const std::string session = session_dir(em);
    std::string config = read_file(session + "/run.toml");
    const std::string links = session + "-links/";
    ASSERT_THAT(config, HasSubstr(links + "hybridtrack-" + em));
    ASSERT_THAT(config, ::testing::Not(HasSubstr("[simulation]")));
    config = replaced(config, links + "hybridtrack-" + em, path("fob"));
    config = replaced(config, links + "hybridtrack-ndi", path("ndi"));
    config = replaced(config, "'tools/", "'" + session + "/tools/");
    config = replaced(config, "'calibration.json'", "'" + session + "/calibration.json'");
    config += "\n[server]\nport = 0\n";
    write("hw.toml", config);
  }

  /// `hybridtrack run` on the emulators for `seconds`; the summary JSON.
  nlohmann::json run_on_emulators(int seconds, const std::string& extra = "") {
    const auto r = run("run --config " + path("hw.toml") + " --duration " + std::to_string(seconds) +
                       " --view none --summary-json " + path("summary.json") + " --poses-csv " + path("poses.csv") +
                       " " + extra);
    EXPECT_EQ(r.exit_code, 0) << r.output << "\nFOB emulator:\n" << fob_->output() << "\nNDI emulator:\n"
                              << ndi_->output();
    output_ = r.output;
    return r.exit_code == 0 ? read_json("summary.json") : nlohmann::json{};
  }

  static const nlohmann::json& device(const nlohmann::json& summary, const std::string& role) {
    for (const auto& d : summary["devices"]) {
      if (d["role"] == role) return d;
    }
    static const nlohmann::json none;
    ADD_FAILURE() << "no device " << role << " in " << summary.dump();
    return none;
  }

  std::unique_ptr<Background> fob_, ndi_;
  std::string epoch_;  ///< the emulators' scene clock (UTC s), for --scene-epoch
  std::string output_;
};

TEST_F(Hardware, TheShippedConfigRunsTheHybridSystemOnEmulatedTrackers) {
  start_emulators();
  const nlohmann::json s = run_on_emulators(6);
  ASSERT_FALSE(s.is_null());
  EXPECT_FALSE(s["ground_truth"].get<bool>());
  const nlohmann::json& em = device(s, "em");
  const nlohmann::json& optical = device(s, "optical");
  EXPECT_EQ(em["driver"], "fob");
  EXPECT_EQ(optical["driver"], "ndi");
  // 144 Hz and about 50 Hz for 6 s (the devices start within the run).
  EXPECT_GT(em["frames"].get<int>(), 500) << output_;
  EXPECT_GT(optical["frames"].get<int>(), 150) << output_;
  EXPECT_EQ(em["faults"].get<int>(), 0) << em.dump();
  EXPECT_EQ(optical["faults"].get<int>(), 0) << optical.dump();
  EXPECT_THAT(em["driver_counts"].get<std::string>(), HasSubstr("rejected 0,"));
  EXPECT_THAT(optical["driver_counts"].get<std::string>(), HasSubstr("bad CRC 0,"));
  // Both tools tracked, fused from both devices, mostly Ok (the EM correction, the
  // registration, the jitter law and the latency are what calibrate-session measured).
  for (const char* tool : {"Stylus", "Reference"}) {
    EXPECT_GT(s["tools"][tool]["served"].get<int>(), 500) << tool;
    EXPECT_GT(s["tools"][tool]["ok_share"].get<double>(), 0.8) << tool << ": " << s["tools"][tool].dump();
  }
}

// Judged against the room the emulators measure: the poses made from serial bytes are as
// accurate as the simulator's own devices give (a wrong hemisphere in the shipped config
// mirrored a stylus sensor: its first pose was 182 mm off, DISTORTED).
TEST_F(Hardware, PosesFromTheEmulatedTrackersMatchTheSceneTruth) {
  start_emulators();
  const nlohmann::json s = run_on_emulators(6, "--scene-epoch " + epoch_);
  ASSERT_FALSE(s.is_null());
  EXPECT_TRUE(s["ground_truth"].get<bool>());
  for (const char* tool : {"Stylus", "Reference"}) {
    const nlohmann::json& t = s["tools"][tool];
    // The moving Stylus carries the clock's share (6.6 ms at 99.9 % from the configured 2 ms
    // optical latency sd): 91.6 % Ok in one CI run beside other tests (85.8 % once before
    // that share), at least 95 % alone; none beyond the limit.
    EXPECT_GT(t["ok_share"].get<double>(), 0.85) << tool << ": " << t.dump();
    EXPECT_LT(t["ok_error_mean_mm"].get<double>(), 0.5) << tool << ": " << t.dump();
    EXPECT_EQ(t["ok_above_limit"].get<int>(), 0) << tool << ": " << t.dump();
  }
  // No occlusion and no steel in or-case's first seconds: every served pose, of any status,
  // is near the truth (5 mm) or states a larger error bound (the first poses, before the
  // filter has settled).
  std::ifstream csv(path("poses.csv"));
  std::string line;
  std::getline(csv, line);
  ASSERT_EQ(line, "t,tool,source,status,x,y,z,qw,qx,qy,qz,error_bound_mm,age_s,flags,true_error_mm");
  int rows = 0;
  while (std::getline(csv, line)) {
    ++rows;
    std::vector<std::string> cells;
    std::stringstream in(line);
    for (std::string cell; std::getline(in, cell, ',');) cells.push_back(cell);
    ASSERT_EQ(cells.size(), 15u) << line;
    const double bound_mm = std::stod(cells[11]);
    const double error_mm = std::stod(cells[14]);
    ASSERT_LT(error_mm, std::max(5.0, bound_mm)) << line;
  }
  EXPECT_GT(rows, 1000);
}

TEST_F(Hardware, AnUnpluggedFlockOfBirdsIsReportedThenReconnected) {
  // The run tracks from about 4.5 s of emulator time (a Flock of Birds reset takes 3.6 s); the
  // bird is gone from 7 s to 9 s, the driver faults after 1 s of silence and reconnects (with
  // another reset) once it answers again.
  start_emulators({"--fault", "unplug:2000@7"});
  const nlohmann::json s = run_on_emulators(14);
  ASSERT_FALSE(s.is_null());
  const nlohmann::json& em = device(s, "em");
  EXPECT_GE(em["faults"].get<int>(), 1) << em.dump();
  EXPECT_GE(em["reconnects"].get<int>(), 1) << em.dump();
  EXPECT_GT(em["other_samples"].get<int>(), 0) << em.dump();
  EXPECT_THAT(em["last_error"].get<std::string>(), HasSubstr("fob")) << em.dump();
  EXPECT_THAT(fob_->output(), HasSubstr("fault unplug"));
  // Tracking went on: the optical device never stopped, and after the reconnection the EM
  // device delivered again (4 birds at 144 Hz: more Ok samples than the 2.5 s before the
  // unplug give).
  EXPECT_EQ(device(s, "optical")["faults"].get<int>(), 0);
  EXPECT_GT(em["ok_samples"].get<int>(), 4 * 144 * 3) << em.dump();
  for (const char* tool : {"Stylus", "Reference"}) EXPECT_GT(s["tools"][tool]["ok_share"].get<double>(), 0.5) << tool;
}

TEST_F(Hardware, BadNdiCrcsAreCountedAndTrackingGoesOn) {
  start_emulators({}, {"--fault", "bad-crc:3@2"});
  const nlohmann::json s = run_on_emulators(5);
  ASSERT_FALSE(s.is_null());
  const nlohmann::json& optical = device(s, "optical");
  EXPECT_THAT(optical["driver_counts"].get<std::string>(), HasSubstr("bad CRC 3,")) << optical.dump();
  EXPECT_EQ(optical["faults"].get<int>(), 0) << optical.dump();
  EXPECT_GT(optical["other_samples"].get<int>(), 0) << optical.dump();  // the frames with a bad CRC: Invalid
}

/// [tools] and [calibration] of the fob calibration session, for hand-written configurations.
std::string session_files(const std::string& em = "fob") {
  const std::string s = session_dir(em);
  return "[tools]\nfiles = [\"" + s + "/tools/reference.toml\", \"" + s + "/tools/stylus.toml\"]\n[calibration]\nfile = \"" +
         s + "/calibration.json\"\n";
}

// collect -> calibrate-session -> run with an NDI Aurora instead of the Flock of Birds: the
// same tool files, a calibration made with the Aurora.
TEST_F(Hardware, TheWorkflowRunsOnAnAuroraAndAPolaris) {
  start_emulators({}, {}, "ndi-aurora");
  const nlohmann::json s = run_on_emulators(6, "--scene-epoch " + epoch_);
  ASSERT_FALSE(s.is_null());
  EXPECT_TRUE(s["ground_truth"].get<bool>());
  EXPECT_EQ(device(s, "em")["driver"], "ndi");
  EXPECT_EQ(device(s, "em")["faults"].get<int>(), 0);
  for (const auto& [tool, min_ok_share] : {std::pair{"Stylus", 0.4}, std::pair{"Reference", 0.8}}) {
    const nlohmann::json& t = s["tools"][tool];
    // The Aurora session's sparse calibration (CV p95 about 2.5 mm) leaves the fused bound
    // near the 2 mm limit during hand-overs, and the clock's share (6.6 ms at 99.9 % from
    // the configured 2 ms optical latency sd, more when the receive jitter measured on a
    // loaded machine is larger) adds 0.66 mm per 100 mm/s: the Stylus was Ok 70-75 % of its
    // first 6 s in eight runs on an idle machine and 50 % in one CI run beside other tests,
    // the Reference 99 %; never Ok beyond the limit.
    EXPECT_GT(t["ok_share"].get<double>(), min_ok_share) << tool << ": " << t.dump();
    EXPECT_LT(t["ok_error_mean_mm"].get<double>(), 0.5) << tool << ": " << t.dump();
    EXPECT_EQ(t["ok_above_limit"].get<int>(), 0) << tool << ": " << t.dump();
  }
  EXPECT_THAT(output_, HasSubstr("device figures: EM jitter"));
  EXPECT_THAT(output_, HasSubstr("(measured over"));
  EXPECT_THAT(output_, HasSubstr("optical latency sd 2.0 ms (configured)"));
}

// Real devices never run on a made-up room: no calibration, a calibration made with another
// EM tracker, or no tool files, and the run refuses to start, naming what is missing and the
// command that makes it.
// The calibration names the serial numbers of the devices it was made with (collect.json,
// from the Flock's SERIAL # and the NDI VER reply): another flock is refused.
TEST_F(Hardware, ADeviceOtherThanTheCalibratedOneIsRefused) {
  const nlohmann::json cal = nlohmann::json::parse(read_file(session_dir("fob") + "/calibration.json"));
  EXPECT_EQ(cal["devices"]["em"]["serial"], "1001") << cal["devices"].dump();
  EXPECT_EQ(cal["devices"]["optical"]["serial"], "P9-00001") << cal["devices"].dump();
  EXPECT_FALSE(cal["devices"]["em"]["model"].get<std::string>().empty());
  start_emulators({"--serial", "2002"});
  const auto r = run("run --config " + path("hw.toml") + " --duration 3 --view none");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("devices.em: the connected device (6DFOB) is serial 2002, but calibration.file"));
  EXPECT_THAT(r.output, HasSubstr("was made with 6DFOB serial 1001"));
}

TEST_F(Hardware, WithoutTheirOwnCalibrationRealDevicesRefuseToStart) {
  const std::string devices = "[devices.em]\ndriver = \"fob\"\nport = \"" + path("fob") +
                              "\"\n[devices.optical]\ndriver = \"ndi\"\nport = \"" + path("ndi") + "\"\n";
  const std::string s = session_dir("fob");
  write("no-cal.toml", devices + "[tools]\nfiles = [\"" + s + "/tools/stylus.toml\"]\n");
  auto r = run("run --config " + path("no-cal.toml") + " --duration 2 --view none --no-server");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("error: calibration.file: a run on fob, ndi or replay devices needs a calibration"));
  EXPECT_THAT(r.output, HasSubstr("hybridtrack collect"));
  write("no-tools.toml", devices + "[calibration]\nfile = \"" + s + "/calibration.json\"\n");
  r = run("run --config " + path("no-tools.toml") + " --duration 2 --view none --no-server");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("error: tools.files: a run on fob, ndi or replay devices needs a tool file"));
  // The Aurora session's calibration with a Flock of Birds configured.
  write("other.toml", devices + session_files("ndi-aurora"));
  r = run("run --config " + path("other.toml") + " --duration 2 --view none --no-server");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("made with EM device kind 'ndi', but devices.em.driver is \"fob\""));
  // The design tool files (sensor offsets not measured yet) with a calibration.
  write("design.toml", devices + "[tools]\nfiles = [\"" + std::string(HYBRIDTRACK_SOURCE_DIR) +
                           "/configs/tools/stylus.toml\"]\n[calibration]\nfile = \"" + s + "/calibration.json\"\n");
  r = run("run --config " + path("design.toml") + " --duration 2 --view none --no-server");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("sensor 's1' of 'Stylus' has no measured T_tool_sensor"));
  // A simulated device cannot stand in for one of them.
  write("mixed.toml", "[devices.em]\ndriver = \"fob\"\nport = \"" + path("fob") + "\"\n" + session_files());
  r = run("run --config " + path("mixed.toml") + " --duration 2 --view none --no-server");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("devices.optical.driver \"sim\": a simulated device cannot be mixed"));
}

// `handeye --tool` writes what it measures into the tool file: the reference sensor's rows of
// the calibration session give the T_tool_sensor calibrate-session found.
TEST_F(Hardware, HandEyeWritesTheMeasuredSensorPoseIntoTheToolFile) {
  const std::string s = session_dir("fob");
  std::ifstream in(s + "/dwells.csv");
  std::string line, rows;
  std::getline(in, line);
  rows = line + "\n";
  int n = 0;
  while (std::getline(in, line)) {
    if (line.find(",Reference,reference,") != std::string::npos) {
      rows += line + "\n";
      ++n;
    }
  }
  ASSERT_GT(n, 10);
  write("reference-pairs.csv", rows);
  write("reference.toml", read_file(std::string(HYBRIDTRACK_SOURCE_DIR) + "/configs/tools/reference.toml"));
  const auto r = run("handeye --pairs " + path("reference-pairs.csv") + " --tool " + path("reference.toml") +
                     " --sensor reference --no-baseline");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("T_tool_sensor of 'reference' written"));
  const std::string written = read("reference.toml");
  EXPECT_THAT(written, HasSubstr("measured = true"));
  EXPECT_THAT(written, HasSubstr("provenance = \"handeye "));
  // The same rows as calibrate-session's: the same position, to the digits both print.
  const std::string session_tool = read_file(s + "/tools/reference.toml");
  const auto position = [](const std::string& text) {
    const std::size_t at = text.find("position_mm = [");
    return text.substr(at, text.find(']', at) - at);
  };
  EXPECT_EQ(position(written).substr(0, 22), position(session_tool).substr(0, 22));
  EXPECT_EQ(run("handeye --pairs " + path("reference-pairs.csv") + " --tool " + path("reference.toml")).exit_code, 2);
}

TEST_F(Hardware, ADeviceThatIsNotThereIsAClearError) {
  write("bad.toml", "[devices.em]\ndriver = \"fob\"\nport = \"" + path("no-such-port") +
                        "\"\n[devices.optical]\ndriver = \"ndi\"\nport = \"" + path("no-such-port") +
                        "\"\n[server]\nport = 0\n" + session_files());
  // With every output open (their threads are running when the device is opened).
  const auto r = run("run --config " + path("bad.toml") + " --duration 2 --view none --poses-csv " +
                     path("poses.csv") + " --record " + path("r.igs.mha"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("terminate")));
  EXPECT_THAT(r.output, HasSubstr("devices.optical: "));
  EXPECT_THAT(r.output, HasSubstr(path("no-such-port") + ": cannot open"));
}

TEST_F(Hardware, EmulateRefusesBadArgumentsNamingThem) {
  auto r = run("emulate fob --fault melt@1 --duration 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("unknown kind 'melt'"));
  r = run("emulate fob --fault stall:100 --duration 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("expected KIND[:N]@SECONDS"));
  r = run("emulate fob --fault bad-crc@1 --duration 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no CRC"));
  r = run("emulate fob --tcp 0 --duration 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no TCP interface"));
  r = run("emulate ndi-polaris --scenario no-such-scenario --duration 1");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no-such-scenario"));
}

TEST_F(Hardware, AnNdiEmulatorOverTcpServesAVegaClient) {
  Background vega({"emulate", "ndi-polaris", "--tcp", "0", "--duration", "60"}, path("vega.log"));
  const std::string line = vega.wait_for_line("listening on 127.0.0.1:");
  ASSERT_FALSE(line.empty()) << vega.output();
  // The EM device replays the fob calibration session's recording (its own clock).
  write("vega.toml", "[devices.optical]\ndriver = \"ndi\"\ntcp = \"127.0.0.1:" + line + "\"\ntool_files = [\"" +
                         std::string(HYBRIDTRACK_SOURCE_DIR) + "/configs/tools/emulated-tool-1.rom\"]\n" +
                         "[devices.em]\ndriver = \"replay\"\nfile = \"" + session_dir("fob") +
                         "/em.csv\"\nfile_format = \"device-csv\"\n[server]\nport = 0\n" + session_files());
  const auto r = run("run --config " + path("vega.toml") + " --duration 3 --view none --summary-json " +
                     path("vega.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output << vega.output();
  const nlohmann::json s = read_json("vega.json");
  const nlohmann::json& optical = device(s, "optical");
  EXPECT_GT(optical["frames"].get<int>(), 50) << optical.dump();
  EXPECT_GT(optical["ok_samples"].get<int>(), 50) << optical.dump();
  EXPECT_EQ(optical["faults"].get<int>(), 0) << optical.dump();
  EXPECT_THAT(vega.output(), HasSubstr("client 127.0.0.1:"));
}


/// A device CSV (`collect` output: t,sensor,status,x,y,z,qw,qx,qy,qz,...) as rows.
struct CsvRow {
  double t = 0.0;
  int sensor = 0;
  std::string status;
  double x = 0, y = 0, z = 0, qw = 1, qx = 0, qy = 0, qz = 0;
  bool em = false;
};
std::vector<CsvRow> read_device_rows(const std::string& path, bool em) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  std::vector<CsvRow> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) cells.push_back(cell);
    if (cells.size() < 10) continue;
    CsvRow r;
    r.t = std::stod(cells[0]);
    r.sensor = std::stoi(cells[1]);
    r.status = cells[2];
    if (r.status == "OK") {
      r.x = std::stod(cells[3]), r.y = std::stod(cells[4]), r.z = std::stod(cells[5]);
      r.qw = std::stod(cells[6]), r.qx = std::stod(cells[7]), r.qy = std::stod(cells[8]), r.qz = std::stod(cells[9]);
    }
    r.em = em;
    rows.push_back(r);
  }
  return rows;
}

/// The 16 numbers of the pose of `r` (row-major 4x4), as PLUS writes a transform.
std::string plus_matrix(const CsvRow& r) {
  const double w = r.qw, x = r.qx, y = r.qy, z = r.qz;
  const double m[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
                          {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
                          {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
  const double t[3] = {r.x, r.y, r.z};
  std::string out;
  char cell[48];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      std::snprintf(cell, sizeof cell, "%.9f ", m[i][j]);
      out += cell;
    }
    std::snprintf(cell, sizeof cell, "%.6f ", t[i]);
    out += cell;
  }
  return out + "0 0 0 1";
}

/// The PLUS name PlusServer would give a channel: optical tools `Tool<k>ToTracker`, EM
/// sensors `Sensor<k>ToEMTracker`.
std::string plus_name(bool em, int channel) {
  return (em ? "Sensor" : "Tool") + std::to_string(channel) + (em ? "ToEMTracker" : "ToTracker");
}

/// The replay speed of the session replays: a sanitizer build running beside other tests
/// drops samples at 20 times real time, so it replays slower.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr const char* kSessionSpeed = "6";
#else
constexpr const char* kSessionSpeed = "20";
#endif

// A PLUS sequence file with both trackers' transforms on one clock, as PlusServer records a
// Polaris and an Aurora (ToolReferenceFrame "Tracker" and "EMTracker"): replayed with
// `file_format = "plus"` for both devices it gives what the session's own device files give.
TEST_F(Hardware, APlusFileWithBothTrackersReplaysAsTheDeviceFilesDo) {
  const std::string session = session_dir("fob");
  std::vector<CsvRow> rows = read_device_rows(session + "/optical.csv", false);
  const std::vector<CsvRow> em = read_device_rows(session + "/em.csv", true);
  rows.insert(rows.end(), em.begin(), em.end());
  std::stable_sort(rows.begin(), rows.end(), [](const CsvRow& a, const CsvRow& b) { return a.t < b.t; });
  ASSERT_GT(rows.size(), 10000u);
  // One PLUS frame per device cycle (the rows of one device with one time).
  std::string frames;
  std::vector<int> optical_channels, em_channels;
  std::size_t frame = 0;
  for (std::size_t i = 0; i < rows.size(); ++frame) {
    char key[32];
    std::snprintf(key, sizeof key, "Seq_Frame%04zu_", frame);
    std::size_t k = i;
    for (; k < rows.size() && rows[k].t == rows[i].t && rows[k].em == rows[i].em; ++k) {
      const CsvRow& r = rows[k];
      std::vector<int>& channels = r.em ? em_channels : optical_channels;
      if (std::find(channels.begin(), channels.end(), r.sensor) == channels.end()) channels.push_back(r.sensor);
      const std::string name = plus_name(r.em, r.sensor);
      frames += std::string(key) + name + "Transform = " + plus_matrix(r) + "\n";
      frames += std::string(key) + name + "TransformStatus = " + (r.status == "OK" ? "OK" : "MISSING") + "\n";
    }
    char stamp[64];
    std::snprintf(stamp, sizeof stamp, "Timestamp = %.9f\n", rows[i].t);
    frames += std::string(key) + stamp;
    i = k;
  }
  write("both.igs.mha", "ObjectType = Image\nNDims = 3\nDimSize = 0 0 " + std::to_string(frame) +
                            "\nElementType = MET_UCHAR\n" + frames + "ElementDataFile = LOCAL\n");
  std::sort(optical_channels.begin(), optical_channels.end());
  std::sort(em_channels.begin(), em_channels.end());
  const auto transforms = [](bool is_em, const std::vector<int>& channels) {
    // Channel k is the k-th listed transform: list them by channel, 1, 2, ...
    std::string list;
    for (int c = 1; c <= channels.back(); ++c) list += (c > 1 ? ", \"" : "\"") + plus_name(is_em, c) + "\"";
    return "[" + list + "]";
  };
  const std::string tail = "[server]\nport = 0\n" + session_files();
  write("plus.toml", "[devices.optical]\ndriver = \"replay\"\nfile = \"both.igs.mha\"\nfile_format = \"plus\"\n"
                     "plus_frame = \"Tracker\"\nplus_transforms = " + transforms(false, optical_channels) +
                     "\n[devices.em]\ndriver = \"replay\"\nfile = \"both.igs.mha\"\nfile_format = \"plus\"\n"
                     "plus_frame = \"EMTracker\"\nplus_transforms = " + transforms(true, em_channels) + "\n" + tail);
  write("csv.toml", "[devices.optical]\ndriver = \"replay\"\nfile = \"" + session + "/optical.csv\"\n"
                    "file_format = \"device-csv\"\n[devices.em]\ndriver = \"replay\"\nfile = \"" + session +
                    "/em.csv\"\nfile_format = \"device-csv\"\n" + tail);
  nlohmann::json summaries[2];
  const char* names[2] = {"plus", "csv"};
  for (int k = 0; k < 2; ++k) {
    const auto r = run(std::string("run --config ") + path(std::string(names[k]) + ".toml") +
                       " --speed " + kSessionSpeed + " --view none --summary-json " +
                       path(std::string(names[k]) + ".json"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    summaries[k] = read_json(std::string(names[k]) + ".json");
  }
  // The same data: every device's Ok samples as from the device files. (Not the frame
  // counts: a paced replay can end with its last frame half read, 12,268 against 12,267 EM
  // frames under TSan in CI on 3d0d2c0.)
  for (const char* role : {"optical", "em"}) {
    EXPECT_EQ(device(summaries[0], role)["ok_samples"], device(summaries[1], role)["ok_samples"]) << role;
  }
  // Both track. Their Ok shares are not compared: a paced replay's served poses depend on
  // the scheduler when other tests run beside it (CI on 107bb9e, release build: Reference
  // 97.0 % from the PLUS file against 88.3 % from the device files; TSan: 93.5 % against
  // 100 % in two runs of the same file), so they say more about the load than the file.
  for (const char* tool : {"Reference", "Stylus"}) {
    for (int k = 0; k < 2; ++k) EXPECT_GT(summaries[k]["tools"][tool]["ok_share"].get<double>(), 0.5) << tool << names[k];
  }
}

// A recording of a run on real (here replayed) devices names no scenario: `replay` takes the
// tools and calibration from the devices' run configuration and serves what was served.
TEST_F(Hardware, ARecordingOfRealDevicesReplaysWithItsToolFiles) {
  const std::string session = session_dir("fob");
  write("csv.toml", "[devices.optical]\ndriver = \"replay\"\nfile = \"" + session + "/optical.csv\"\n"
                    "file_format = \"device-csv\"\n[devices.em]\ndriver = \"replay\"\nfile = \"" + session +
                    "/em.csv\"\nfile_format = \"device-csv\"\n[server]\nport = 0\n" + session_files());
  auto r = run("run --config " + path("csv.toml") + " --speed 20 --duration 20 --view none --record " +
               path("rec.igs.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run("replay " + path("rec.igs.mha") + " --speed 0");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("a recording of real devices names no scenario: give the run configuration"));
  r = run("replay " + path("rec.igs.mha") + " --speed 0 --config " + path("csv.toml") + " --summary-json " +
          path("replay.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json s = read_json("replay.json");
  EXPECT_GT(s["compared_poses"].get<int>(), 1000) << s.dump();
  EXPECT_EQ(s["status_differs"].get<int>(), 0) << s.dump();
  EXPECT_LT(s["max_position_difference_mm"].get<double>(), 1e-6) << s.dump();
  // Tool files for other tools than recorded are refused.
  write("one.toml", replaced(read("csv.toml"), session + "/tools/reference.toml\", \"", ""));
  r = run("replay " + path("rec.igs.mha") + " --speed 0 --config " + path("one.toml"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("the recording has 2 tools, the configuration's tool files 1"));
}

}  // namespace
