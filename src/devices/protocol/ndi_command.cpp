// Combined API commands: formatting and reading both styles, the COMM settings and the
// tool set-up commands (PINIT, PENA, PHF, PHSR, PHRQ, PVWR, TX, BX).
#include <fmt/format.h>

#include <algorithm>
#include <cassert>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices {
namespace {

bool valid_name(std::string_view name) {
  return !name.empty() &&
         std::all_of(name.begin(), name.end(), [](char c) { return (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9'); });
}

bool printable_ascii(std::string_view text) {
  return std::all_of(text.begin(), text.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u <= 0x7E;
  });
}

std::string hex2(std::uint32_t value) {
  std::string out;
  detail::append_hex(out, value, 2);
  return out;
}

struct BaudCode {
  char code;
  std::uint32_t baud;
};
constexpr std::array<BaudCode, 9> kBaudCodes{{{'0', 9600},
                                              {'1', 14400},
                                              {'2', 19200},
                                              {'3', 38400},
                                              {'4', 57600},
                                              {'5', 115200},
                                              {'6', 921600},
                                              {'7', 1228739},
                                              {'A', 230400}}};

}  // namespace

std::string format_ndi_command(std::string_view name, std::string_view parameters, NdiCommandStyle style) {
  assert(valid_name(name) && "NDI command names are upper-case letters and digits");
  assert(printable_ascii(parameters) && "NDI command parameters are printable ASCII");
  std::string out;
  out.reserve(name.size() + parameters.size() + 6);
  out.append(name);
  if (style == NdiCommandStyle::Crc) {
    out.push_back(':');
    out.append(parameters);
    detail::append_hex(out, ndi_crc16(out), 4);
  } else if (!parameters.empty()) {
    out.push_back(' ');
    out.append(parameters);
  }
  out.push_back('\r');
  return out;
}

Result<NdiCommand> parse_ndi_command(std::string_view text) {
  std::string_view line = text;
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.empty()) return fail(ErrorCode::Parse, "empty NDI command");
  if (!printable_ascii(line)) {
    return fail(ErrorCode::Parse,
                fmt::format("NDI command '{}' holds a byte outside printable ASCII", detail::printable(line)));
  }
  const std::size_t separator = line.find_first_of(": ");
  NdiCommand command;
  command.name = std::string(line.substr(0, separator));
  if (!valid_name(command.name)) {
    return fail(ErrorCode::Parse, fmt::format("NDI command '{}': name '{}' is not upper-case letters and digits",
                                              detail::printable(line), detail::printable(command.name)));
  }
  if (separator == std::string_view::npos) {
    command.style = NdiCommandStyle::Space;
    return command;
  }
  if (line[separator] == ' ') {
    command.style = NdiCommandStyle::Space;
    std::string_view rest = line.substr(separator + 1);
    while (!rest.empty() && rest.back() == ' ') rest.remove_suffix(1);
    command.parameters = std::string(rest);
    return command;
  }
  command.style = NdiCommandStyle::Crc;
  const std::string_view rest = line.substr(separator + 1);
  if (rest.size() < 4) {
    return fail(ErrorCode::Parse, fmt::format("NDI command '{}': {} characters after ':' cannot hold the 4-digit CRC",
                                              detail::printable(line), rest.size()));
  }
  const std::string_view crc_text = rest.substr(rest.size() - 4);
  const std::optional<std::uint32_t> crc = detail::parse_hex(crc_text);
  const std::string_view covered = line.substr(0, line.size() - 4);
  if (!crc) {
    return fail(ErrorCode::Parse,
                fmt::format("NDI command '{}': CRC '{}' is not 4 hex digits", detail::printable(covered), crc_text));
  }
  const std::uint16_t computed = ndi_crc16(covered);
  if (*crc != computed) {
    return fail(ErrorCode::Parse, fmt::format("NDI command '{}' CRC 0x{:04X} != computed 0x{:04X}",
                                              detail::printable(covered), *crc, computed));
  }
  command.parameters = std::string(rest.substr(0, rest.size() - 4));
  command.crc = static_cast<std::uint16_t>(*crc);
  return command;
}

Result<std::uint16_t> ndi_reply_option_of(const NdiCommand& command) {
  if (command.parameters.empty()) return ndi_reply_option::kTransforms;
  const std::optional<std::uint32_t> option =
      command.parameters.size() == 4 ? detail::parse_hex(command.parameters) : std::nullopt;
  if (!option) {
    return fail(ErrorCode::Parse, fmt::format("{} reply option '{}' is not 4 hex digits", command.name,
                                              detail::printable(command.parameters)));
  }
  if ((*option & ~static_cast<std::uint32_t>(ndi_reply_option::kSupported)) != 0) {
    return fail(ErrorCode::Parse,
                fmt::format("{} reply option 0x{:04X} has bits 0x{:04X} that are not decoded here", command.name,
                            *option, *option & ~static_cast<std::uint32_t>(ndi_reply_option::kSupported)));
  }
  return static_cast<std::uint16_t>(*option);
}

Result<char> ndi_baud_code(std::uint32_t baud) {
  for (const BaudCode& entry : kBaudCodes) {
    if (entry.baud == baud) return entry.code;
  }
  return fail(ErrorCode::InvalidArgument, fmt::format("baud rate {} has no COMM code", baud));
}

Result<std::uint32_t> ndi_baud_rate(char code) {
  const char upper = code >= 'a' && code <= 'z' ? static_cast<char>(code - 'a' + 'A') : code;
  for (const BaudCode& entry : kBaudCodes) {
    if (entry.code == upper) return entry.baud;
  }
  return fail(ErrorCode::Parse, fmt::format("COMM baud code '{}' is none of 0-7, A", detail::printable({&code, 1})));
}

Result<std::string> format_comm_parameters(const NdiCommSettings& settings) {
  const Result<char> baud = ndi_baud_code(settings.baud);
  if (!baud) return std::unexpected(baud.error());
  if (settings.data_bits != 8 && settings.data_bits != 7) {
    return fail(ErrorCode::InvalidArgument, fmt::format("COMM data bits {} is neither 8 nor 7", settings.data_bits));
  }
  if (settings.stop_bits != 1 && settings.stop_bits != 2) {
    return fail(ErrorCode::InvalidArgument, fmt::format("COMM stop bits {} is neither 1 nor 2", settings.stop_bits));
  }
  std::string out;
  out.push_back(*baud);
  out.push_back(settings.data_bits == 8 ? '0' : '1');
  out.push_back(settings.parity == NdiParity::None ? '0' : settings.parity == NdiParity::Odd ? '1' : '2');
  out.push_back(settings.stop_bits == 1 ? '0' : '1');
  out.push_back(settings.handshake ? '1' : '0');
  return out;
}

Result<NdiCommSettings> parse_comm_parameters(std::string_view parameters) {
  if (parameters.size() != 5) {
    return fail(ErrorCode::Parse, fmt::format("COMM parameters '{}' are not 5 digits", detail::printable(parameters)));
  }
  NdiCommSettings settings;
  const Result<std::uint32_t> baud = ndi_baud_rate(parameters[0]);
  if (!baud) return std::unexpected(baud.error());
  settings.baud = *baud;
  const auto digit_error = [&](std::string_view what, char c, std::string_view allowed) {
    return fail(ErrorCode::Parse,
                fmt::format("COMM parameters '{}': {} digit '{}' is none of {}", detail::printable(parameters), what,
                            detail::printable({&c, 1}), allowed));
  };
  switch (parameters[1]) {
    case '0':
      settings.data_bits = 8;
      break;
    case '1':
      settings.data_bits = 7;
      break;
    default:
      return digit_error("data bits", parameters[1], "0 (8 bits), 1 (7 bits)");
  }
  switch (parameters[2]) {
    case '0':
      settings.parity = NdiParity::None;
      break;
    case '1':
      settings.parity = NdiParity::Odd;
      break;
    case '2':
      settings.parity = NdiParity::Even;
      break;
    default:
      return digit_error("parity", parameters[2], "0 (none), 1 (odd), 2 (even)");
  }
  switch (parameters[3]) {
    case '0':
      settings.stop_bits = 1;
      break;
    case '1':
      settings.stop_bits = 2;
      break;
    default:
      return digit_error("stop bits", parameters[3], "0 (1 bit), 1 (2 bits)");
  }
  switch (parameters[4]) {
    case '0':
      settings.handshake = false;
      break;
    case '1':
      settings.handshake = true;
      break;
    default:
      return digit_error("handshake", parameters[4], "0 (off), 1 (on)");
  }
  return settings;
}

std::string ndi_pinit_command(std::uint8_t handle) {
  return format_ndi_command("PINIT", hex2(handle));
}

std::string ndi_pena_command(std::uint8_t handle, NdiToolPriority priority) {
  const char mode = priority == NdiToolPriority::Static ? 'S' : priority == NdiToolPriority::Dynamic ? 'D' : 'B';
  return format_ndi_command("PENA", hex2(handle) + mode);
}

std::string ndi_phf_command(std::uint8_t handle) {
  return format_ndi_command("PHF", hex2(handle));
}

std::string ndi_phsr_command(std::uint8_t option) {
  return format_ndi_command("PHSR", hex2(option));
}

std::string ndi_tx_command(std::uint16_t reply_option) {
  std::string option;
  detail::append_hex(option, reply_option, 4);
  return format_ndi_command("TX", option);
}

std::string ndi_bx_command(std::uint16_t reply_option) {
  std::string option;
  detail::append_hex(option, reply_option, 4);
  return format_ndi_command("BX", option);
}

Result<std::string> ndi_phrq_command(const NdiPhrqRequest& request) {
  const auto check = [](std::string_view field, std::string_view what, std::size_t size) -> Result<void> {
    if (field.size() != size || !printable_ascii(field)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("PHRQ {} '{}' is not {} printable characters", what, detail::printable(field), size));
    }
    return {};
  };
  const std::string system_type(1, request.system_type);
  const std::string tool_type(1, request.tool_type);
  for (const Result<void>& r : {check(request.hardware_device, "hardware device", 8),
                                check(system_type, "system type", 1), check(tool_type, "tool type", 1),
                                check(request.port, "port number", 2), check(request.dummy_tool, "dummy tool", 2)}) {
    if (!r) return std::unexpected(r.error());
  }
  return format_ndi_command("PHRQ",
                            request.hardware_device + system_type + tool_type + request.port + request.dummy_tool);
}

Result<std::vector<std::string>> ndi_pvwr_commands(std::uint8_t handle, std::span<const std::uint8_t> tool_definition) {
  if (tool_definition.empty()) return fail(ErrorCode::InvalidArgument, "PVWR: the tool definition file is empty");
  if (tool_definition.size() > 0x10000) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("PVWR: the tool definition file has {} bytes, more than the 65536 the 4-hex "
                            "address reaches",
                            tool_definition.size()));
  }
  std::vector<std::string> commands;
  commands.reserve((tool_definition.size() + kNdiPvwrChunkBytes - 1) / kNdiPvwrChunkBytes);
  for (std::size_t address = 0; address < tool_definition.size(); address += kNdiPvwrChunkBytes) {
    std::string parameters = hex2(handle);
    detail::append_hex(parameters, static_cast<std::uint32_t>(address), 4);
    for (std::size_t k = 0; k < kNdiPvwrChunkBytes; ++k) {
      const std::size_t at = address + k;
      detail::append_hex(parameters, at < tool_definition.size() ? tool_definition[at] : 0U, 2);
    }
    commands.push_back(format_ndi_command("PVWR", parameters));
  }
  return commands;
}

Result<NdiPvwrChunk> parse_pvwr_parameters(std::string_view parameters) {
  constexpr std::size_t kSize = 2 + 4 + 2 * kNdiPvwrChunkBytes;
  if (parameters.size() != kSize) {
    return fail(ErrorCode::Parse, fmt::format("PVWR parameters have {} characters, not {} (handle, address, 64 bytes)",
                                              parameters.size(), kSize));
  }
  NdiPvwrChunk chunk;
  const std::optional<std::uint32_t> handle = detail::parse_hex(parameters.substr(0, 2));
  const std::optional<std::uint32_t> address = detail::parse_hex(parameters.substr(2, 4));
  if (!handle) {
    return fail(ErrorCode::Parse,
                fmt::format("PVWR handle '{}' is not hex", detail::printable(parameters.substr(0, 2))));
  }
  if (!address) {
    return fail(ErrorCode::Parse,
                fmt::format("PVWR address '{}' is not hex", detail::printable(parameters.substr(2, 4))));
  }
  chunk.handle = static_cast<std::uint8_t>(*handle);
  chunk.address = static_cast<std::uint16_t>(*address);
  for (std::size_t k = 0; k < kNdiPvwrChunkBytes; ++k) {
    const std::string_view byte = parameters.substr(6 + 2 * k, 2);
    const std::optional<std::uint32_t> value = detail::parse_hex(byte);
    if (!value) {
      return fail(ErrorCode::Parse, fmt::format("PVWR data byte {} '{}' is not hex", k, detail::printable(byte)));
    }
    chunk.bytes[k] = static_cast<std::uint8_t>(*value);
  }
  return chunk;
}

}  // namespace hybridtrack::devices
