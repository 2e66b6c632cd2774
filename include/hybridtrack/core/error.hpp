#pragma once
/// Failures that input can cause, returned as `std::expected<T, Error>`.
/// Programming errors are assertions, not `Error`s.

#include <expected>
#include <string>
#include <string_view>

namespace hybridtrack {

/// What kind of input was wrong. The message says which value and why.
enum class ErrorCode {
  InvalidArgument,  ///< a value outside its documented domain (NaN, negative count, ...)
  Degenerate,       ///< geometry that does not determine the answer (collinear points, ...)
  Parse,            ///< text or bytes that do not follow their format
  Io,               ///< a file or stream that cannot be opened, read or written
  NotFound,         ///< a named item (column, transform, file) is absent
};

/// Human-readable name of an error code ("parse", "degenerate", ...).
[[nodiscard]] std::string_view to_string(ErrorCode code) noexcept;

/// A failure with a message that names the offending value, e.g.
/// "point set is collinear: singular values 141.4, 2.1e-09, 0".
struct Error {
  ErrorCode code = ErrorCode::InvalidArgument;
  std::string message;

  /// The same error with `context` put in front: "pairs.csv: line 4: ...".
  [[nodiscard]] Error with_context(std::string_view context) const;
};

/// Shorthand for a value or an `Error`.
template <class T>
using Result = std::expected<T, Error>;

/// Builds the unexpected branch of a `Result` in one call.
[[nodiscard]] inline std::unexpected<Error> fail(ErrorCode code, std::string message) {
  return std::unexpected<Error>(Error{code, std::move(message)});
}

}  // namespace hybridtrack
