#include "hybridtrack/devices/protocol/fob_framer.hpp"

#include <fmt/format.h>

namespace hybridtrack::devices {

Error to_error(const FobRejection& rejection, unsigned max_address) {
  const auto byte = static_cast<unsigned>(rejection.byte);
  switch (rejection.reason) {
    case FobRejectReason::PhasingBitInRecord:
      return Error{ErrorCode::Parse,
                   fmt::format("FOB record byte {} has the phasing bit set (0x{:02X}): record rejected",
                               rejection.byte_index, byte)};
    case FobRejectReason::BadGroupAddress:
      return Error{ErrorCode::Parse, fmt::format("FOB record byte {} is FBB address {}, outside 1..{}: record rejected",
                                                 rejection.byte_index, byte, max_address)};
  }
  return Error{ErrorCode::Parse, "FOB record rejected"};
}

FobFramer::FobFramer(FobRecordLayout layout, unsigned max_address) : layout_(layout), max_address_(max_address) {}

void FobFramer::set_layout(FobRecordLayout layout) {
  layout_ = layout;
  fill_ = 0;
}

void FobFramer::reject(FobRejectReason reason, std::size_t index, std::uint8_t byte) noexcept {
  if (reason == FobRejectReason::PhasingBitInRecord) {
    ++counts_.rejected_phasing;
  } else {
    ++counts_.rejected_address;
  }
  counts_.last_rejection = FobRejection{reason, index, byte};
}

bool FobFramer::push(std::uint8_t byte) noexcept {
  const bool phasing = (byte & kFobPhasingBit) != 0;
  if (fill_ == 0) {
    if (!phasing) {
      ++counts_.discarded_bytes;
      return false;
    }
  } else if (phasing) {
    // Bytes of this record were lost: drop it, and let this byte start the next one.
    reject(FobRejectReason::PhasingBitInRecord, fill_, byte);
    fill_ = 0;
  }
  buffer_[fill_++] = byte;
  const std::size_t size = layout_.bytes();
  if (fill_ < size) return false;
  fill_ = 0;
  if (layout_.group_mode) {
    const std::uint8_t address = buffer_[size - 1];
    if (address == 0 || address > max_address_) {
      reject(FobRejectReason::BadGroupAddress, size - 1, address);
      return false;
    }
  }
  ++counts_.records;
  return true;
}

}  // namespace hybridtrack::devices
