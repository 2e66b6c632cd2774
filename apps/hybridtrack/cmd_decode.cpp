// `hybridtrack decode fob|ndi FILE`: a tracker capture (a log of the exchange, or the raw
// bytes the device sent) decoded into one CSV row per measurement, problems on stderr.
#include <fmt/core.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/devices/protocol/capture_decoder.hpp"
#include "hybridtrack/devices/protocol/capture_log.hpp"

namespace hybridtrack::app {
namespace {

struct DecodeArgs {
  std::string protocol;
  std::string file;
  bool raw = false;
  std::string format = "position-angles";
  int scale = 36;
  bool group = false;
  bool button = false;
  std::string out_path;
};

const std::map<std::string, devices::FobRecordFormat>& format_names() {
  using devices::FobRecordFormat;
  static const std::map<std::string, FobRecordFormat> names{
      {"position", FobRecordFormat::Position},
      {"angles", FobRecordFormat::Angles},
      {"matrix", FobRecordFormat::Matrix},
      {"position-angles", FobRecordFormat::PositionAngles},
      {"position-matrix", FobRecordFormat::PositionMatrix},
      {"quaternion", FobRecordFormat::Quaternion},
      {"position-quaternion", FobRecordFormat::PositionQuaternion},
  };
  return names;
}

std::string cell(double v) {
  return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string();
}

std::string csv_of(const devices::DecodedCapture& decoded) {
  std::string out = "t,line,sensor,status,x,y,z,qw,qx,qy,qz,quality,note\n";
  for (const devices::DecodedRecord& r : decoded.records) {
    out += r.t_s ? fmt::format("{:.6f}", *r.t_s) : std::string();
    out += fmt::format(",{},{},{}", r.line, r.sensor, to_string(r.status));
    if (r.position_mm) {
      out += fmt::format(",{:.4f},{:.4f},{:.4f}", r.position_mm->x(), r.position_mm->y(), r.position_mm->z());
    } else {
      out += ",,,";
    }
    if (r.pose) {
      const Eigen::Quaterniond& q = r.pose->rotation();
      out += fmt::format(",{:.6f},{:.6f},{:.6f},{:.6f}", q.w(), q.x(), q.y(), q.z());
    } else {
      out += ",,,,";
    }
    out += "," + cell(r.quality) + "," + r.note + "\n";
  }
  return out;
}

int run_decode(const DecodeArgs& args) {
  const bool fob = args.protocol == "fob";
  devices::DecodedCapture decoded;
  if (args.raw) {
    std::ifstream in(args.file, std::ios::binary);
    if (!in) {
      fmt::print(stderr, "error: {}: cannot open the raw capture\n", args.file);
      return kExitInputError;
    }
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (in.bad()) {
      fmt::print(stderr, "error: {}: cannot read the raw capture\n", args.file);
      return kExitInputError;
    }
    if (fob) {
      devices::FobRecordLayout layout;
      layout.format = format_names().at(args.format);
      layout.group_mode = args.group;
      layout.button_mode = args.button;
      const auto scale = args.scale == 72 ? devices::FobPositionScale::Inches72 : devices::FobPositionScale::Inches36;
      decoded = devices::decode_fob_bytes(bytes, layout, scale);
    } else {
      decoded = devices::decode_ndi_bytes(bytes);
    }
  } else {
    const Result<devices::CaptureLog> log = devices::read_capture_log(args.file);
    if (!log) {
      const std::string& m = log.error().message;
      // The reader's message names the file; make sure of it.
      fmt::print(stderr, "error: {}\n", m.find(args.file) == std::string::npos ? args.file + ": " + m : m);
      return kExitInputError;
    }
    decoded = fob ? devices::decode_fob_capture(*log) : devices::decode_ndi_capture(*log);
  }

  const std::string csv = csv_of(decoded);
  if (args.out_path.empty()) {
    std::fwrite(csv.data(), 1, csv.size(), stdout);
    std::fflush(stdout);
  } else {
    std::ofstream out(args.out_path, std::ios::binary);
    out << csv;
    if (!out) {
      fmt::print(stderr, "error: {}: cannot write the CSV\n", args.out_path);
      return kExitInputError;
    }
  }

  for (const devices::CaptureProblem& p : decoded.problems) {
    fmt::print(stderr, "problem: {} {}: {}\n", args.raw ? "byte" : "line", p.line, p.message);
  }
  std::map<std::string, std::size_t> by_status;
  for (const devices::DecodedRecord& r : decoded.records) ++by_status[std::string(to_string(r.status))];
  std::string statuses;
  for (const auto& [name, n] : by_status) statuses += fmt::format("{}{} {}", statuses.empty() ? "" : ", ", name, n);
  fmt::print(stderr, "{}: {} records ({}), {} problems\n", args.file, decoded.records.size(),
             statuses.empty() ? "none" : statuses, decoded.problems.size());
  return kExitOk;
}

}  // namespace

void add_decode_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<DecodeArgs>();
  CLI::App* cmd = app.add_subcommand("decode", "Decode a Flock of Birds or NDI capture into CSV (problems on stderr)");
  cmd->add_option("protocol", args->protocol, "fob or ndi")->required()->check(CLI::IsMember({"fob", "ndi"}));
  cmd->add_option("file", args->file, "Capture log (IGSTK, NDI sample or sent/recv), or raw bytes with --raw")
      ->required();
  cmd->add_flag("--raw", args->raw, "FILE is a binary capture of the bytes the device sent");
  std::vector<std::string> formats;
  for (const auto& [name, format] : format_names()) formats.push_back(name);
  cmd->add_option("--format", args->format, "FOB --raw: the record format (default position-angles)")
      ->check(CLI::IsMember(formats));
  cmd->add_option("--scale", args->scale, "FOB --raw: position full scale in inches, 36 or 72 (default 36)")
      ->check(CLI::IsMember({36, 72}));
  cmd->add_flag("--group", args->group, "FOB --raw: group mode (each record ends with the bird's address)");
  cmd->add_flag("--button", args->button, "FOB --raw: button mode (a button byte after the words)");
  cmd->add_option("--out", args->out_path, "Write the CSV to this file instead of stdout");
  cmd->callback([args, &exit_code] { exit_code = run_decode(*args); });
}

}  // namespace hybridtrack::app
