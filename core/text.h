// Helpers for what comes from outside: bytes echoed into a message, sizes
// multiplied, documents nested. Every message that quotes client input goes
// through Printable, so an error can always be put into JSON, a gRPC status
// or a log line; every size product that a client controls goes through
// CheckedMul.
//
//   return InvalidArgumentError("format: " + Printable(name) + " (expected csv)");
//   int64_t n;  if (!CheckedMul({nx, ny, nz}, &n)) return ...overflow...;
//   int frames;  if (!DoubleToInt(std::round(x), 1, 1000000, &frames)) return ...range...;
#pragma once

#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>

namespace voxcap {

// True when `s` is well-formed UTF-8 (no overlongs, no surrogates, <= U+10FFFF).
bool IsValidUtf8(std::string_view s);

// `s` quoted and made safe to show: valid UTF-8 printable text is kept,
// control characters, quotes, backslashes and invalid bytes become \xNN
// escapes, and anything past `max_bytes` input bytes is cut with "...".
// The result is always valid, printable UTF-8.
std::string Printable(std::string_view s, size_t max_bytes = 120);

// A name a client gives (session, camera): 1..max_bytes bytes of valid UTF-8
// with no control characters (NUL included). Empty message when it is fine.
std::string CheckName(std::string_view s, size_t max_bytes);

// a * b * ... into *out; false (and *out untouched) on overflow or a negative factor.
bool CheckedMul(std::initializer_list<int64_t> factors, int64_t* out);

// `v` (already rounded as the caller wants) into *out when it is finite and
// within [lo, hi]; false (and *out untouched) otherwise. A bare static_cast
// of an out-of-range double is undefined behaviour, and parsed numbers are
// whatever a client wrote.
bool DoubleToInt(double v, int lo, int hi, int* out);

// Deepest nesting of a YAML or JSON document, counted conservatively (flow
// brackets, block indentation levels and "- " sequence entries; quoted
// strings and comments skipped), so a parser that recurses can be refused a
// document before it overflows its stack.
int NestingDepth(std::string_view text);

}  // namespace voxcap
