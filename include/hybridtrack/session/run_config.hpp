#pragma once
/// The configuration file of `hybridtrack run` (TOML; commented example in
/// `configs/hybridtrack.toml`, reference in docs/configuration.md). Every key is optional:
/// an empty file, like no file, runs the embedded default (the simulated `or-case` with a
/// start-up calibration and fused tracking of all its tools). Unknown keys and bad values
/// are errors that name the key and its line.
///
/// Tunables left out keep the library's defaults, so the file only says what it changes:
/// those fields are `std::optional` here.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::session {

/// [simulation]: the simulated devices (the drivers issue adds real ones).
struct SimulationConfig {
  std::string scenario = "or-case";    ///< built-in scenario name or scene file path
  std::optional<std::uint64_t> seed;   ///< noise seed of the run; unset: the scene's seed + 1
  double speed = 1.0;                  ///< real-time factor (> 0), or 0: as fast as possible
};

/// [calibration]: the EM-to-optical calibration the EM readings are corrected with.
struct CalibrationConfig {
  /// A calibration file (`hybridtrack calibrate`); empty: fit one at start-up from a
  /// calibration run of the scenario, or load it from the cache.
  std::string file;
  std::string method = "poly";  ///< field model of the start-up fit: nearest | trilinear | poly | rbf
  /// Folder of cached start-up calibrations; empty: $XDG_CACHE_HOME/hybridtrack (or
  /// ~/.cache/hybridtrack); "none": always fit, never cache.
  std::string cache_dir;
};

/// [devices.optical] and [devices.em]: which device it is and how its samples are put on one
/// clock. The device's sensors, in the order it reports them (FOB: FBB addresses; NDI: ROM
/// tools in `tool_files` order, then wired ports), are the scenario's sensors of that kind in
/// scenario order (EM sensor k; the k-th tool with LEDs), which is how `hybridtrack emulate`
/// serves them.
struct DeviceConfig {
  /// "sim": the scenario's simulated device; "fob": an Ascension Flock of Birds; "ndi": an NDI
  /// Polaris, Aurora or Vega; "replay": the device's samples in a session recording.
  std::string driver = "sim";
  /// Host receive time minus measurement time (s, >= 0); unset: the device's own figure
  /// (the simulator's; 0 for hardware) or, for EM with `calibrate_latency`, estimated.
  std::optional<double> latency_s;
  /// optical: the latency's uncertainty (s, 1 sd, >= 0) as its documentation or the user's
  /// own measurement gives it; unset: the calibration's figure, else assumed 5 ms. With the
  /// receive jitter it sets how far a moving tool's bound grows (`fusion::time_bound_s`).
  std::optional<double> latency_sd_s;
  std::string port;              ///< fob, ndi: serial port ("/dev/ttyUSB0")
  std::string tcp;               ///< ndi: "host:port" of a TCP device (Vega), instead of `port`
  std::optional<int> baud;       ///< fob: the bird's DIP-switch rate (115200); ndi: the rate COMM switches to (115200)
  std::optional<double> error_mm;  ///< RMS error stated for the device's poses (mm, > 0); unset: the driver's figure
  // Flock of Birds
  std::size_t birds = 1;                        ///< 1: a standalone bird; more: group mode, FBB addresses 1..N
  std::string format = "position/quaternion";   ///< "position/angles", "position/matrix" or "position/quaternion"
  int scale_in = 36;                            ///< position full scale (in): 36 or 72
  std::string hemisphere = "forward";           ///< forward, aft, upper, lower, left, right
  std::string acquisition = "stream";           ///< "stream" or "point"
  // NDI
  std::vector<std::string> tool_files;  ///< tool definition (ROM) files loaded with PVWR (Polaris passive tools)
  std::string reply = "bx";             ///< tracking reply: "bx" (binary) or "tx" (text)
  // Replay
  std::string file;  ///< replay: the recording
  /// replay: what `file` is: "recording" (`hybridtrack run --record`, or a PLUS file read as
  /// optical only), "device-csv" (one device's samples, `hybridtrack collect` or `decode`
  /// output), "ndi-track" (an NDI Track / ToolBox export: its k-th tool is channel k + 1) or
  /// "plus" (this device's transforms of a PLUS file made elsewhere, `io/plus_device.hpp`).
  std::string file_format = "recording";
  /// replay, plus: the device's ToolReferenceFrame ("Tracker"): its transforms are
  /// `<Tool>To<plus_frame>`.
  std::string plus_frame;
  /// replay, plus: its transforms in channel order; empty: every `*To<plus_frame>`, sorted.
  std::vector<std::string> plus_transforms;
  /// replay, ndi-track: the device's frame-counter rate (Hz; Polaris 60, Aurora 320): the
  /// export has no clock of its own.
  std::optional<double> counter_rate_hz;
  /// replay: added to the file's times (s), to put two devices' files on one clock (`hybridtrack
  /// calibrate-session` measures it for files that share no clock).
  double time_offset_s = 0.0;

  /// A real (or emulated) device: "fob" or "ndi", read in real time.
  [[nodiscard]] bool hardware() const { return driver == "fob" || driver == "ndi"; }
};

/// [fusion]: the per-tool estimator (fields as `fusion::FusionOptions`).
struct FusionConfig {
  std::string mode = "fused";          ///< "fused" (Kalman filter) or "arbitration" (the paper's Fig. 1)
  std::string reference = "optical";   ///< "optical", or the name of a tracked reference tool
  std::optional<double> error_limit_mm;      ///< a pose with a larger bound is never Ok (mm, > 0)
  std::optional<double> max_optical_age_s;   ///< an older optical measurement is not current (s, > 0)
  std::optional<double> max_em_age_s;        ///< an older EM measurement is not current (s, > 0)
  std::optional<double> missing_after_s;     ///< Stale up to this age, then Missing (s, >= both ages)
  std::optional<double> handover_s;          ///< time a hand-over jump is spread over (s, >= 0)
  std::optional<double> bias_time_constant_s;  ///< online EM bias smoothing (s, > 0)
  /// Estimate the EM latency relative to the optical one from the calibration run by motion
  /// cross-correlation (temporal calibration) instead of taking it from [devices.em].
  bool calibrate_latency = false;
};

/// [tools]: which tools to track.
struct ToolsConfig {
  std::vector<std::string> track;  ///< simulated devices: tool names; empty: every tool of the scenario
  /// Tool files (`io/tool_file.hpp`), one per tool: what a run on real, emulated or replayed
  /// devices tracks (required there; the simulated devices take their tools from the scene).
  std::vector<std::string> files;
};

/// [output]: what the run shows and writes.
struct OutputConfig {
  /// "auto" (live view on a terminal, a line per second otherwise), "live", "lines", "none".
  std::string view = "auto";
  std::string poses_csv;     ///< every served pose with status, source, bound (and truth); empty: none
  std::string summary_json;  ///< the run's summary; empty: none
  /// Record every consumed device sample and every served pose set here (PLUS sequence
  /// metafile, `.igs.mha`; `hybridtrack replay` reads it back); empty: no recording.
  std::string record;
};

/// [server]: the OpenIGTLink server (fields as `igtl::ServerOptions`).
struct ServerConfig {
  bool enabled = true;             ///< serve poses over OpenIGTLink
  std::string host = "127.0.0.1";  ///< IPv4 address to listen on ("0.0.0.0": every interface)
  std::uint16_t port = 18944;      ///< 0: any free port (printed at start)
  double max_rate_hz = 0.0;        ///< per-tool TRANSFORM rate cap (Hz); 0: every pose set
  bool valid_transforms_only = true;  ///< TRANSFORM only for Ok poses (PlusServer's SendValidTransformsOnly)
  std::size_t client_queue_messages = 512;  ///< messages a slow client may have waiting (oldest dropped)
  std::size_t max_clients = 32;             ///< connections beyond this are accepted and closed at once
};

/// A whole configuration file.
struct RunConfig {
  SimulationConfig simulation;
  CalibrationConfig calibration;
  DeviceConfig optical;
  DeviceConfig em;
  FusionConfig fusion;
  ToolsConfig tools;
  OutputConfig output;
  ServerConfig server;
  std::optional<double> duration_s;  ///< [run] duration_s: stop after this (s, > 0); unset: the scenario's end
};

/// Parses a configuration from TOML text; `source` names it in messages. Errors are
/// "SOURCE: line N: KEY: what" (Parse for syntax, unknown keys and wrong types;
/// InvalidArgument for values out of their domain, e.g. an unknown mode).
[[nodiscard]] Result<RunConfig> parse_run_config(std::string_view text, std::string_view source);

/// Reads and parses a configuration file (NotFound / Io when it cannot be read).
/// Input files named in a configuration file (calibration.file, tools.files, devices.*.tool_files,
/// devices.*.file) are relative to the file's folder; outputs are relative to the working folder.
[[nodiscard]] Result<RunConfig> read_run_config(const std::filesystem::path& path);

/// Makes the relative input paths of `config` relative to `base` (see `read_run_config`).
void resolve_input_paths(RunConfig& config, const std::filesystem::path& base);

}  // namespace hybridtrack::session
