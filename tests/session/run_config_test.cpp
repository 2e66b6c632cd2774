#include "hybridtrack/session/run_config.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "io/temp_dir.hpp"

namespace hybridtrack::session {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

/// The error of parsing `text` as "run.toml" (fails the test if it parses), checking its code.
std::string error_of(const std::string& text, ErrorCode code) {
  const Result<RunConfig> config = parse_run_config(text, "run.toml");
  EXPECT_FALSE(config) << text;
  if (config) return {};
  EXPECT_EQ(config.error().code, code) << config.error().message;
  EXPECT_THAT(config.error().message, StartsWith("run.toml: "));
  return config.error().message;
}

/// Checks every field of `config` against the defaults of `RunConfig{}`.
void expect_defaults(const RunConfig& config) {
  const RunConfig d;
  EXPECT_EQ(config.duration_s, d.duration_s);
  EXPECT_EQ(config.simulation.scenario, d.simulation.scenario);
  EXPECT_EQ(config.simulation.seed, d.simulation.seed);
  EXPECT_EQ(config.simulation.speed, d.simulation.speed);
  EXPECT_EQ(config.calibration.file, d.calibration.file);
  EXPECT_EQ(config.calibration.method, d.calibration.method);
  EXPECT_EQ(config.calibration.cache_dir, d.calibration.cache_dir);
  EXPECT_EQ(config.optical.latency_s, d.optical.latency_s);
  EXPECT_EQ(config.em.latency_s, d.em.latency_s);
  EXPECT_EQ(config.fusion.mode, d.fusion.mode);
  EXPECT_EQ(config.fusion.reference, d.fusion.reference);
  EXPECT_EQ(config.fusion.error_limit_mm, d.fusion.error_limit_mm);
  EXPECT_EQ(config.fusion.max_optical_age_s, d.fusion.max_optical_age_s);
  EXPECT_EQ(config.fusion.max_em_age_s, d.fusion.max_em_age_s);
  EXPECT_EQ(config.fusion.missing_after_s, d.fusion.missing_after_s);
  EXPECT_EQ(config.fusion.handover_s, d.fusion.handover_s);
  EXPECT_EQ(config.fusion.bias_time_constant_s, d.fusion.bias_time_constant_s);
  EXPECT_EQ(config.fusion.calibrate_latency, d.fusion.calibrate_latency);
  EXPECT_EQ(config.tools.track, d.tools.track);
  EXPECT_EQ(config.output.view, d.output.view);
  EXPECT_EQ(config.output.poses_csv, d.output.poses_csv);
  EXPECT_EQ(config.output.summary_json, d.output.summary_json);
  EXPECT_EQ(config.output.record, d.output.record);
  EXPECT_EQ(config.server.enabled, d.server.enabled);
  EXPECT_EQ(config.server.host, d.server.host);
  EXPECT_EQ(config.server.port, d.server.port);
  EXPECT_EQ(config.server.max_rate_hz, d.server.max_rate_hz);
  EXPECT_EQ(config.server.valid_transforms_only, d.server.valid_transforms_only);
  EXPECT_EQ(config.server.client_queue_messages, d.server.client_queue_messages);
  EXPECT_EQ(config.server.max_clients, d.server.max_clients);
}

// --- known answers ------------------------------------------------------------------------

TEST(RunConfig, EmptyTextGivesDefaults) {
  const Result<RunConfig> config = parse_run_config("", "run.toml");
  ASSERT_TRUE(config) << config.error().message;
  expect_defaults(*config);
  // The documented defaults themselves, so a changed default is noticed here.
  EXPECT_EQ(config->simulation.scenario, "or-case");
  EXPECT_FALSE(config->simulation.seed);
  EXPECT_EQ(config->simulation.speed, 1.0);
  EXPECT_EQ(config->calibration.method, "poly");
  EXPECT_EQ(config->fusion.mode, "fused");
  EXPECT_EQ(config->fusion.reference, "optical");
  EXPECT_EQ(config->output.view, "auto");
  EXPECT_FALSE(config->duration_s);
  EXPECT_TRUE(config->output.record.empty());
  EXPECT_TRUE(config->server.enabled);
  EXPECT_EQ(config->server.host, "127.0.0.1");
  EXPECT_EQ(config->server.port, 18944);
  EXPECT_EQ(config->server.max_rate_hz, 0.0);
  EXPECT_TRUE(config->server.valid_transforms_only);
}

TEST(RunConfig, EmptyTablesAndCommentsGiveDefaults) {
  const Result<RunConfig> config = parse_run_config(R"(# nothing set
[run]
[simulation]
[calibration]
[devices]
[devices.optical]
[devices.em]
[fusion]
[tools]
[output]
[server]
)",
                                                    "run.toml");
  ASSERT_TRUE(config) << config.error().message;
  expect_defaults(*config);
}

TEST(RunConfig, FullDocumentSetsEveryField) {
  const Result<RunConfig> config = parse_run_config(R"(
[run]
duration_s = 12.5

[simulation]
scenario = "paper-lab"
seed = 42
speed = 0

[calibration]
file = "cal/or.json"
method = "rbf"
cache_dir = "none"

[devices.optical]
latency_s = 0.004
latency_sd_s = 0.002

[devices.em]
latency_s = 0.012

[fusion]
mode = "arbitration"
reference = "Reference"
error_limit_mm = 1.5
max_optical_age_s = 0.04
max_em_age_s = 0.06
missing_after_s = 0.75
handover_s = 0.0
bias_time_constant_s = 0.8
calibrate_latency = true

[tools]
track = ["Stylus", "Reference"]

[output]
view = "lines"
poses_csv = "out/poses.csv"
summary_json = "out/summary.json"
record = "out/session.igs.mha"

[server]
enabled = false
host = "0.0.0.0"
port = 18945
max_rate_hz = 60
valid_transforms_only = false
client_queue_messages = 64
max_clients = 4
)",
                                                    "run.toml");
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_EQ(config->duration_s, 12.5);
  EXPECT_EQ(config->simulation.scenario, "paper-lab");
  EXPECT_EQ(config->simulation.seed, 42u);
  EXPECT_EQ(config->simulation.speed, 0.0);
  EXPECT_EQ(config->calibration.file, "cal/or.json");
  EXPECT_EQ(config->calibration.method, "rbf");
  EXPECT_EQ(config->calibration.cache_dir, "none");
  EXPECT_EQ(config->optical.latency_s, 0.004);
  EXPECT_EQ(config->optical.latency_sd_s, 0.002);
  EXPECT_EQ(config->em.latency_s, 0.012);
  EXPECT_FALSE(config->em.latency_sd_s);
  EXPECT_EQ(config->fusion.mode, "arbitration");
  EXPECT_EQ(config->fusion.reference, "Reference");
  EXPECT_EQ(config->fusion.error_limit_mm, 1.5);
  EXPECT_EQ(config->fusion.max_optical_age_s, 0.04);
  EXPECT_EQ(config->fusion.max_em_age_s, 0.06);
  EXPECT_EQ(config->fusion.missing_after_s, 0.75);
  EXPECT_EQ(config->fusion.handover_s, 0.0);
  EXPECT_EQ(config->fusion.bias_time_constant_s, 0.8);
  EXPECT_TRUE(config->fusion.calibrate_latency);
  EXPECT_EQ(config->tools.track, (std::vector<std::string>{"Stylus", "Reference"}));
  EXPECT_EQ(config->output.view, "lines");
  EXPECT_EQ(config->output.poses_csv, "out/poses.csv");
  EXPECT_EQ(config->output.summary_json, "out/summary.json");
  EXPECT_EQ(config->output.record, "out/session.igs.mha");
  EXPECT_FALSE(config->server.enabled);
  EXPECT_EQ(config->server.host, "0.0.0.0");
  EXPECT_EQ(config->server.port, 18945);
  EXPECT_EQ(config->server.max_rate_hz, 60.0);
  EXPECT_FALSE(config->server.valid_transforms_only);
  EXPECT_EQ(config->server.client_queue_messages, 64u);
  EXPECT_EQ(config->server.max_clients, 4u);
}

TEST(RunConfig, IntegersAreAcceptedAsNumbers) {
  const Result<RunConfig> config = parse_run_config(R"(
run.duration_s = 30
simulation.speed = 2
devices.em.latency_s = 0
fusion.error_limit_mm = 3
)",
                                                    "run.toml");
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_EQ(config->duration_s, 30.0);
  EXPECT_EQ(config->simulation.speed, 2.0);
  EXPECT_EQ(config->em.latency_s, 0.0);
  EXPECT_EQ(config->fusion.error_limit_mm, 3.0);
}

TEST(RunConfig, EveryMethodModeAndViewIsAccepted) {
  for (const char* method : {"nearest", "trilinear", "poly", "rbf"}) {
    const Result<RunConfig> config =
        parse_run_config(std::string("[calibration]\nmethod = \"") + method + "\"\n", "run.toml");
    ASSERT_TRUE(config) << config.error().message;
    EXPECT_EQ(config->calibration.method, method);
  }
  for (const char* mode : {"fused", "arbitration"}) {
    const Result<RunConfig> config = parse_run_config(std::string("[fusion]\nmode = \"") + mode + "\"\n", "run.toml");
    ASSERT_TRUE(config) << config.error().message;
    EXPECT_EQ(config->fusion.mode, mode);
  }
  for (const char* view : {"auto", "live", "lines", "none"}) {
    const Result<RunConfig> config = parse_run_config(std::string("[output]\nview = \"") + view + "\"\n", "run.toml");
    ASSERT_TRUE(config) << config.error().message;
    EXPECT_EQ(config->output.view, view);
  }
}

TEST(RunConfig, MissingAfterAloneIsNotCrossChecked) {
  // Only keys given in the file are cross-checked; left-out ones are not compared.
  const Result<RunConfig> config = parse_run_config("[fusion]\nmissing_after_s = 0.01\n", "run.toml");
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_EQ(config->fusion.missing_after_s, 0.01);
}

TEST(RunConfig, MissingAfterEqualToTheAgesIsAccepted) {
  const Result<RunConfig> config =
      parse_run_config("[fusion]\nmax_optical_age_s = 0.1\nmax_em_age_s = 0.1\nmissing_after_s = 0.1\n", "run.toml");
  ASSERT_TRUE(config) << config.error().message;
}

// --- unknown keys -------------------------------------------------------------------------

TEST(RunConfigErrors, UnknownTopLevelKeyNamesKeyAndLine) {
  const std::string message = error_of("[simulation]\nspeed = 1\n[logging]\nlevel = 2\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 3: logging: unknown key"));
  EXPECT_THAT(message, HasSubstr("run, simulation, calibration, devices, fusion, tools, output"));
}

TEST(RunConfigErrors, UnknownTopLevelValueNamesKeyAndLine) {
  const std::string message = error_of("\n\nverbose = true\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 3: verbose: unknown key"));
}

TEST(RunConfigErrors, UnknownKeyInTableNamesKeyAndLine) {
  const std::string message = error_of("[fusion]\nmode = \"fused\"\nerror_limit = 2.0\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 3: fusion.error_limit: unknown key"));
  EXPECT_THAT(message, HasSubstr("error_limit_mm"));
}

TEST(RunConfigErrors, UnknownDeviceNamesKeyAndLine) {
  const std::string message = error_of("[devices.optical]\nlatency_s = 0.0\n[devices.ultrasound]\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 3: devices.ultrasound: unknown key (allowed here: optical, em)"));
}

TEST(RunConfigErrors, UnknownKeyInDeviceTableNamesKeyAndLine) {
  const std::string message = error_of("[devices.em]\nlatency_s = 0.01\nlatency_ms = 10\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 3: devices.em.latency_ms: unknown key (allowed here: driver, latency_s, latency_sd_s, port"));
}

TEST(RunConfigErrors, ANegativeLatencySdNamesKeyAndValue) {
  EXPECT_THAT(error_of("[devices.optical]\nlatency_sd_s = -0.002\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: devices.optical.latency_sd_s: must be >= 0, got -0.002"));
}

TEST(RunConfigErrors, UnknownKeyInEachTableIsAnError) {
  for (const char* table : {"run", "simulation", "calibration", "fusion", "tools", "output", "server"}) {
    const std::string message = error_of(std::string("[") + table + "]\nbogus = 1\n", ErrorCode::Parse);
    EXPECT_THAT(message, HasSubstr(std::string("line 2: ") + table + ".bogus: unknown key"));
  }
}

// --- wrong types --------------------------------------------------------------------------

TEST(RunConfigErrors, StringWhereANumberIsExpected) {
  const std::string message = error_of("[simulation]\nspeed = \"abc\"\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("line 2: simulation.speed: expected a number, got string \"abc\""));
}

TEST(RunConfigErrors, WrongTypesNameKeyTypeAndValue) {
  EXPECT_THAT(error_of("[simulation]\nseed = 1.5\n", ErrorCode::Parse),
              HasSubstr("line 2: simulation.seed: expected an integer, got floating-point number 1.5"));
  EXPECT_THAT(error_of("[simulation]\nscenario = 3\n", ErrorCode::Parse),
              HasSubstr("line 2: simulation.scenario: expected a string, got integer 3"));
  EXPECT_THAT(error_of("[fusion]\ncalibrate_latency = \"yes\"\n", ErrorCode::Parse),
              HasSubstr("line 2: fusion.calibrate_latency: expected a boolean (true or false), got string \"yes\""));
  EXPECT_THAT(error_of("[tools]\ntrack = \"Stylus\"\n", ErrorCode::Parse),
              HasSubstr("line 2: tools.track: expected an array of tool names, got string \"Stylus\""));
  EXPECT_THAT(error_of("[tools]\ntrack = [\"Stylus\", 7]\n", ErrorCode::Parse),
              HasSubstr("line 2: tools.track[1]: expected a string, got integer 7"));
  EXPECT_THAT(error_of("\nfusion = 3\n", ErrorCode::Parse),
              HasSubstr("line 2: fusion: expected a table, got integer 3"));
  EXPECT_THAT(error_of("[server]\nport = \"18944\"\n", ErrorCode::Parse),
              HasSubstr("line 2: server.port: expected an integer, got string \"18944\""));
  EXPECT_THAT(error_of("[server]\nenabled = 1\n", ErrorCode::Parse),
              HasSubstr("line 2: server.enabled: expected a boolean (true or false), got integer 1"));
  EXPECT_THAT(error_of("[devices]\nem = 0.01\n", ErrorCode::Parse),
              HasSubstr("line 2: devices.em: expected a table, got floating-point number 0.01"));
}

// --- values out of their domain -----------------------------------------------------------

TEST(RunConfigErrors, NegativeLatency) {
  EXPECT_THAT(error_of("[devices.optical]\nlatency_s = -0.01\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: devices.optical.latency_s: must be >= 0, got -0.01"));
}

TEST(RunConfigErrors, UnknownFusionMode) {
  EXPECT_THAT(error_of("[fusion]\nmode = \"kalman\"\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: fusion.mode: must be \"fused\" or \"arbitration\", got \"kalman\""));
}

TEST(RunConfigErrors, UnknownCalibrationMethod) {
  EXPECT_THAT(error_of("[calibration]\nmethod = \"cubic\"\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: calibration.method: must be one of \"nearest\", \"trilinear\", \"poly\", or \"rbf\", "
                        "got \"cubic\""));
}

TEST(RunConfigErrors, NegativeSpeed) {
  EXPECT_THAT(error_of("[simulation]\nspeed = -1\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: simulation.speed: must be >= 0, got -1"));
}

TEST(RunConfigErrors, DuplicateToolNames) {
  EXPECT_THAT(
      error_of("[tools]\ntrack = [\n  \"Stylus\",\n  \"Reference\",\n  \"Stylus\",\n]\n", ErrorCode::InvalidArgument),
      HasSubstr("line 5: tools.track[2]: \"Stylus\" is listed twice"));
}

TEST(RunConfigErrors, MissingAfterShorterThanMaxEmAge) {
  const std::string message =
      error_of("[fusion]\nmax_em_age_s = 0.2\nmissing_after_s = 0.1\n", ErrorCode::InvalidArgument);
  EXPECT_THAT(message, HasSubstr("line 3: fusion.missing_after_s: must be >= fusion.max_em_age_s = 0.2, got 0.1"));
}

TEST(RunConfigErrors, MissingAfterShorterThanMaxOpticalAge) {
  const std::string message =
      error_of("[fusion]\nmissing_after_s = 0.1\nmax_optical_age_s = 0.3\n", ErrorCode::InvalidArgument);
  EXPECT_THAT(message, HasSubstr("line 2: fusion.missing_after_s: must be >= fusion.max_optical_age_s = 0.3"));
}

TEST(RunConfigErrors, OtherValuesOutOfDomain) {
  EXPECT_THAT(error_of("[run]\nduration_s = 0\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: run.duration_s: must be > 0, got 0"));
  EXPECT_THAT(error_of("[simulation]\nseed = -1\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: simulation.seed: must be >= 0, got -1"));
  EXPECT_THAT(error_of("[simulation]\nscenario = \"\"\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: simulation.scenario: must be a non-empty string, got \"\""));
  EXPECT_THAT(error_of("[simulation]\nspeed = nan\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: simulation.speed: must be a finite number, got nan"));
  EXPECT_THAT(error_of("[fusion]\nreference = \"\"\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: fusion.reference: must be a non-empty string"));
  EXPECT_THAT(error_of("[fusion]\nerror_limit_mm = 0.0\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: fusion.error_limit_mm: must be > 0, got 0.0"));
  EXPECT_THAT(error_of("[fusion]\nhandover_s = -0.1\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: fusion.handover_s: must be >= 0, got -0.1"));
  EXPECT_THAT(error_of("[fusion]\nbias_time_constant_s = 0\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: fusion.bias_time_constant_s: must be > 0, got 0"));
  EXPECT_THAT(error_of("[tools]\ntrack = [\"\"]\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: tools.track[0]: must be a non-empty string"));
  EXPECT_THAT(
      error_of("[output]\nview = \"fancy\"\n", ErrorCode::InvalidArgument),
      HasSubstr("line 2: output.view: must be one of \"auto\", \"live\", \"lines\", or \"none\", got \"fancy\""));
  EXPECT_THAT(error_of("[server]\nport = 70000\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.port: must be a port number from 0 to 65535, got 70000"));
  EXPECT_THAT(error_of("[server]\nport = -1\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.port: must be a port number from 0 to 65535, got -1"));
  EXPECT_THAT(error_of("[server]\nmax_rate_hz = -5\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.max_rate_hz: must be >= 0, got -5"));
  EXPECT_THAT(error_of("[server]\nclient_queue_messages = 0\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.client_queue_messages: must be from 1 to 1000000, got 0"));
  EXPECT_THAT(error_of("[server]\nmax_clients = 5000\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.max_clients: must be from 1 to 1024, got 5000"));
  EXPECT_THAT(error_of("[server]\nhost = \"\"\n", ErrorCode::InvalidArgument),
              HasSubstr("line 2: server.host: must be a non-empty string"));
}

// --- syntax -------------------------------------------------------------------------------

TEST(RunConfigErrors, SyntaxErrorReportsItsLine) {
  const std::string message = error_of("[simulation]\nspeed = 1.0\nscenario = \"or-case\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("run.toml: line 3"));
}

TEST(RunConfigErrors, RedefinedKeyIsASyntaxError) {
  const std::string message = error_of("[simulation]\nspeed = 1.0\nspeed = 2.0\n", ErrorCode::Parse);
  EXPECT_THAT(message, HasSubstr("run.toml: line 3"));
}

// --- files --------------------------------------------------------------------------------

TEST(RunConfigFile, MissingFileIsNotFound) {
  const io::testing::TempDir dir;
  const std::filesystem::path path = dir / "absent.toml";
  const Result<RunConfig> config = read_run_config(path);
  ASSERT_FALSE(config);
  EXPECT_EQ(config.error().code, ErrorCode::NotFound) << config.error().message;
  EXPECT_THAT(config.error().message, HasSubstr(path.string()));
}

TEST(RunConfigFile, DirectoryIsAnIoError) {
  const io::testing::TempDir dir;
  const Result<RunConfig> config = read_run_config(dir.path());
  ASSERT_FALSE(config);
  EXPECT_EQ(config.error().code, ErrorCode::Io) << config.error().message;
}

TEST(RunConfigFile, ErrorsNameThePath) {
  const io::testing::TempDir dir;
  const std::filesystem::path path = dir / "run.toml";
  {
    std::ofstream out(path);
    out << "[output]\nview = \"lines\"\ncolour = true\n";
  }
  const Result<RunConfig> config = read_run_config(path);
  ASSERT_FALSE(config);
  EXPECT_EQ(config.error().code, ErrorCode::Parse);
  EXPECT_THAT(config.error().message, StartsWith(path.string() + ": line 3: output.colour: unknown key"));
}

TEST(RunConfigFile, ReadsAFile) {
  const io::testing::TempDir dir;
  const std::filesystem::path path = dir / "run.toml";
  {
    std::ofstream out(path);
    out << "[tools]\ntrack = [\"Stylus\"]\n";
  }
  const Result<RunConfig> config = read_run_config(path);
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_EQ(config->tools.track, std::vector<std::string>{"Stylus"});
}

TEST(RunConfigFile, ShippedExampleGivesTheDefaults) {
  const std::filesystem::path path = std::filesystem::path(HYBRIDTRACK_SOURCE_DIR) / "configs" / "hybridtrack.toml";
  const Result<RunConfig> config = read_run_config(path);
  ASSERT_TRUE(config) << config.error().message;
  expect_defaults(*config);
}

}  // namespace
}  // namespace hybridtrack::session

namespace hybridtrack::session {
namespace {

TEST(RunConfigDevices, ReadsHardwareDriversAndTheirSettings) {
  auto c = parse_run_config(R"(
[devices.em]
driver = "fob"
port = "/dev/ttyUSB0"
baud = 115200
birds = 3
format = "position/matrix"
scale_in = 72
hemisphere = "upper"
acquisition = "point"
error_mm = 1.8
[devices.optical]
driver = "ndi"
tcp = "10.0.0.5:8765"
tool_files = ["a.rom", "b.rom"]
reply = "tx"
latency_s = 0.02
)",
                            "hw.toml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->em.driver, "fob");
  EXPECT_EQ(c->em.port, "/dev/ttyUSB0");
  EXPECT_EQ(c->em.baud, 115200);
  EXPECT_EQ(c->em.birds, 3u);
  EXPECT_EQ(c->em.format, "position/matrix");
  EXPECT_EQ(c->em.scale_in, 72);
  EXPECT_EQ(c->em.hemisphere, "upper");
  EXPECT_EQ(c->em.acquisition, "point");
  EXPECT_EQ(c->em.error_mm, 1.8);
  EXPECT_EQ(c->optical.driver, "ndi");
  EXPECT_EQ(c->optical.tcp, "10.0.0.5:8765");
  EXPECT_EQ(c->optical.tool_files, (std::vector<std::string>{"a.rom", "b.rom"}));
  EXPECT_EQ(c->optical.reply, "tx");
  EXPECT_EQ(c->optical.latency_s, 0.02);

  auto d = parse_run_config("", "empty.toml");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->em.driver, "sim");
  EXPECT_EQ(d->optical.driver, "sim");
}

TEST(RunConfigDevices, RefusesInconsistentDeviceSectionsNamingTheKey) {
  const auto error_of = [](const char* text) {
    auto c = parse_run_config(text, "hw.toml");
    return c ? std::string("(parsed)") : c.error().message;
  };
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"fob\"\n"), ::testing::HasSubstr("devices.em: driver \"fob\" needs port"));
  EXPECT_THAT(error_of("[devices.optical]\ndriver = \"ndi\"\nport = \"/dev/a\"\ntcp = \"h:1\"\n"),
              ::testing::HasSubstr("needs either port (serial) or tcp"));
  EXPECT_THAT(error_of("[devices.em]\nport = \"/dev/a\"\n"),
              ::testing::HasSubstr("line 2: devices.em.port: only for driver fob or ndi, but driver is \"sim\""));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"ndi\"\nport = \"/dev/a\"\nbirds = 2\n"),
              ::testing::HasSubstr("devices.em.birds: only for driver fob"));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"fob\"\nport = \"/dev/a\"\nscale_in = 48\n"),
              ::testing::HasSubstr("devices.em.scale_in: must be 36 or 72, got 48"));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"fob\"\nport = \"/dev/a\"\nbirds = 15\n"),
              ::testing::HasSubstr("devices.em.birds: must be from 1 to 14, got 15"));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"serial\"\n"), ::testing::HasSubstr("devices.em.driver: must be one of"));
  EXPECT_THAT(error_of("[devices.optical]\ndriver = \"replay\"\n"), ::testing::HasSubstr("needs file"));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"replay\"\nfile = \"a.mha\"\nfile_format = \"plus\"\n"),
              ::testing::HasSubstr("devices.em: driver \"replay\" needs plus_frame for a plus file"));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"replay\"\nfile = \"a.csv\"\nfile_format = \"device-csv\"\n"
                       "plus_frame = \"EMTracker\"\n"),
              ::testing::HasSubstr("line 5: devices.em.plus_frame: only for file_format \"plus\""));
  EXPECT_THAT(error_of("[devices.em]\ndriver = \"replay\"\nfile = \"a.mha\"\nfile_format = \"plus\"\n"
                       "plus_frame = \"EMTracker\"\nplus_transforms = \"Sensor1ToEMTracker\"\n"),
              ::testing::HasSubstr("devices.em.plus_transforms: expected an array of transform names"));
}

TEST(RunConfigDevices, APlusFileDeviceNamesItsFrameAndTransforms) {
  auto c = parse_run_config("[devices.em]\ndriver = \"replay\"\nfile = \"both.igs.mha\"\nfile_format = \"plus\"\n"
                            "plus_frame = \"EMTracker\"\nplus_transforms = [\"TipToEMTracker\", \"TailToEMTracker\"]\n",
                            "hw.toml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->em.file_format, "plus");
  EXPECT_EQ(c->em.plus_frame, "EMTracker");
  EXPECT_EQ(c->em.plus_transforms, (std::vector<std::string>{"TipToEMTracker", "TailToEMTracker"}));
}

}  // namespace
}  // namespace hybridtrack::session
