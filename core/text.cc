#include "core/text.h"

#include <vector>

namespace voxcap {
namespace {

// Length of the UTF-8 sequence at s[i], or 0 when it is not well-formed.
size_t Utf8Length(std::string_view s, size_t i) {
  const auto b = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = b(i);
  if (c < 0x80) return 1;
  size_t n = 0;
  uint32_t cp = 0;
  if ((c & 0xE0) == 0xC0) {
    n = 2;
    cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    n = 3;
    cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    n = 4;
    cp = c & 0x07;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    if ((b(i + k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (b(i + k) & 0x3F);
  }
  static constexpr uint32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

}  // namespace

bool IsValidUtf8(std::string_view s) {
  for (size_t i = 0; i < s.size();) {
    const size_t n = Utf8Length(s, i);
    if (n == 0) return false;
    i += n;
  }
  return true;
}

std::string Printable(std::string_view s, size_t max_bytes) {
  static const char kHex[] = "0123456789abcdef";
  std::string out = "\"";
  size_t i = 0;
  while (i < s.size() && i < max_bytes) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const size_t n = Utf8Length(s, i);
    // C1 controls (U+0080..U+009F) are escaped like C0 ones.
    const bool c1 = n == 2 && c == 0xC2 && static_cast<unsigned char>(s[i + 1]) < 0xA0;
    if (n == 0 || c < 0x20 || c == 0x7F || c == '"' || c == '\\' || c1) {
      const size_t len = n == 0 ? 1 : n;
      for (size_t k = 0; k < len; ++k) {
        const unsigned char x = static_cast<unsigned char>(s[i + k]);
        out += "\\x";
        out += kHex[x >> 4];
        out += kHex[x & 15];
      }
      i += len;
    } else {
      out.append(s.substr(i, n));
      i += n;
    }
  }
  out += '"';
  if (i < s.size()) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

std::string CheckName(std::string_view s, size_t max_bytes) {
  if (s.empty()) return "must not be empty";
  if (s.size() > max_bytes) {
    return std::to_string(s.size()) + " bytes (at most " + std::to_string(max_bytes) + ")";
  }
  if (!IsValidUtf8(s)) return Printable(s) + " is not valid UTF-8";
  for (size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const bool c1 = c == 0xC2 && i + 1 < s.size() && static_cast<unsigned char>(s[i + 1]) < 0xA0;
    if (c < 0x20 || c == 0x7F || c1) return Printable(s) + " holds a control character";
  }
  return "";
}

bool CheckedMul(std::initializer_list<int64_t> factors, int64_t* out) {
  int64_t acc = 1;
  for (int64_t f : factors) {
    if (f < 0 || __builtin_mul_overflow(acc, f, &acc)) return false;
  }
  *out = acc;
  return true;
}

bool DoubleToInt(double v, int lo, int hi, int* out) {
  // NaN fails both comparisons.
  if (!(v >= static_cast<double>(lo) && v <= static_cast<double>(hi))) return false;
  *out = static_cast<int>(v);
  return true;
}

int NestingDepth(std::string_view text) {
  int flow = 0, deepest = 0, flow_base = 0;
  std::vector<size_t> indents;  // open block levels (indentation columns)
  size_t i = 0;
  while (i < text.size()) {
    // Start of a line: block structure from indentation and "- " entries.
    size_t col = 0;
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i, ++col;
    const bool blank = i >= text.size() || text[i] == '\n' || text[i] == '\r' || text[i] == '#';
    int line_depth = flow > 0 ? flow_base : 0;
    if (!blank && flow == 0) {
      while (!indents.empty() && indents.back() >= col) indents.pop_back();
      indents.push_back(col);
      line_depth = static_cast<int>(indents.size());
      // Compact nested sequences: "- - - x" opens one level per dash.
      while (i + 1 < text.size() && text[i] == '-' && (text[i + 1] == ' ' || text[i + 1] == '\t')) {
        ++line_depth;
        i += 2;
        while (i < text.size() && text[i] == ' ') ++i;
      }
    }
    // The rest of the line: flow brackets outside quotes and comments.
    char quote = 0;
    bool prev_space = true;
    for (; i < text.size() && (quote || text[i] != '\n'); ++i) {
      const char c = text[i];
      if (quote) {
        if (c == '\\' && quote == '"') {
          ++i;
        } else if (c == quote) {
          quote = 0;
        }
        continue;
      }
      if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '#' && prev_space) {
        while (i < text.size() && text[i] != '\n') ++i;
        break;
      } else if (c == '[' || c == '{') {
        if (flow++ == 0) flow_base = line_depth;
        deepest = std::max(deepest, line_depth + flow);
      } else if ((c == ']' || c == '}') && flow > 0) {
        --flow;
      }
      prev_space = c == ' ' || c == '\t';
    }
    deepest = std::max(deepest, line_depth + flow);
    if (i < text.size()) ++i;  // the newline
  }
  return deepest;
}

}  // namespace voxcap
