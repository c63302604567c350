// Status and StatusOr<T>: how every fallible function reports an error across a
// module boundary. Codes map one-to-one onto gRPC status codes (Abseil style),
// so the server can forward them without a translation table.
//
//   StatusOr<Rig> rig = ReadRig("rig.yaml");
//   if (!rig.ok()) return rig.status();
//   UseRig(*rig);
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace voxcap {

// Same numeric values as grpc::StatusCode.
enum class StatusCode : int {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,
  kDeadlineExceeded = 4,
  kNotFound = 5,
  kAlreadyExists = 6,
  kPermissionDenied = 7,
  kResourceExhausted = 8,
  kFailedPrecondition = 9,
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,
  kUnavailable = 14,
  kDataLoss = 15,
  kUnauthenticated = 16,
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "INVALID_ARGUMENT: rig.yaml: cameras[2].camera_matrix: fx must be > 0".
  std::string ToString() const;

  // Returns a copy with `prefix + ": "` in front of the message (context on the way up).
  Status WithPrefix(const std::string& prefix) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status OkStatus() { return Status(); }
inline Status InvalidArgumentError(std::string m) {
  return Status(StatusCode::kInvalidArgument, std::move(m));
}
inline Status NotFoundError(std::string m) { return Status(StatusCode::kNotFound, std::move(m)); }
inline Status InternalError(std::string m) { return Status(StatusCode::kInternal, std::move(m)); }
inline Status FailedPreconditionError(std::string m) {
  return Status(StatusCode::kFailedPrecondition, std::move(m));
}
inline Status OutOfRangeError(std::string m) {
  return Status(StatusCode::kOutOfRange, std::move(m));
}
inline Status DataLossError(std::string m) { return Status(StatusCode::kDataLoss, std::move(m)); }
inline Status ResourceExhaustedError(std::string m) {
  return Status(StatusCode::kResourceExhausted, std::move(m));
}
inline Status UnavailableError(std::string m) {
  return Status(StatusCode::kUnavailable, std::move(m));
}

// A value or the error that prevented it. Constructing from an OK status is a
// programmer error.
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(Status status) : v_(std::move(status)) {  // NOLINT: implicit by design
    assert(!std::get<Status>(v_).ok());
  }
  StatusOr(T value) : v_(std::move(value)) {}  // NOLINT: implicit by design

  bool ok() const { return std::holds_alternative<T>(v_); }
  Status status() const { return ok() ? Status() : std::get<Status>(v_); }

  T& value() & { return std::get<T>(v_); }
  const T& value() const& { return std::get<T>(v_); }
  T&& value() && { return std::get<T>(std::move(v_)); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  std::variant<Status, T> v_;
};

}  // namespace voxcap

// Early return on error: VOXCAP_RETURN_IF_ERROR(WriteRig(rig, path));
#define VOXCAP_RETURN_IF_ERROR(expr)            \
  do {                                          \
    ::voxcap::Status voxcap_status_ = (expr);   \
    if (!voxcap_status_.ok()) return voxcap_status_; \
  } while (0)

#define VOXCAP_CONCAT_INNER(a, b) a##b
#define VOXCAP_CONCAT(a, b) VOXCAP_CONCAT_INNER(a, b)
// VOXCAP_ASSIGN_OR_RETURN(Rig rig, ReadRig(path));
#define VOXCAP_ASSIGN_OR_RETURN(lhs, expr) \
  VOXCAP_ASSIGN_OR_RETURN_IMPL(VOXCAP_CONCAT(voxcap_or_, __LINE__), lhs, expr)
// NOLINTNEXTLINE(bugprone-macro-parentheses): lhs may be a declaration
#define VOXCAP_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return tmp.status();                \
  lhs = std::move(tmp).value()
