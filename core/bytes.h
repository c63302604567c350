// A small binary writer and a bounds-checked reader for the pipeline's own
// state snapshots (session checkpoints: labeler tracks, pose history).
//
// Written by hand rather than with a serialization library because the
// format is private to one build family, tiny (integers, doubles, vectors),
// and pipeline/ links no protobuf; what matters is that a damaged or
// truncated snapshot (it comes back from a database file) can never read
// out of bounds or allocate without limit: every read checks the bytes left,
// and every count is checked against them before anything is reserved.
//
//   ByteWriter w;  w.U32(7);  w.F64(1.5);  w.Varints(ids);
//   ByteReader r(w.bytes());
//   uint32_t n;  double x;  std::vector<uint32_t> v;
//   if (!r.U32(&n) || !r.F64(&x) || !r.Varints(&v, max)) return DataLossError(...);
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

namespace voxcap {

class ByteWriter {
 public:
  void U8(uint8_t v) { out_.push_back(static_cast<char>(v)); }
  void U32(uint32_t v) { Raw(&v, sizeof v); }
  void I64(int64_t v) { Raw(&v, sizeof v); }
  void F32(float v) { Raw(&v, sizeof v); }
  void F64(double v) { Raw(&v, sizeof v); }
  void Varint(uint64_t v) {
    while (v >= 0x80) {
      U8(static_cast<uint8_t>(v | 0x80));
      v >>= 7;
    }
    U8(static_cast<uint8_t>(v));
  }
  // A count, then each value as a varint.
  template <typename T>
  void Varints(const std::vector<T>& v) {
    Varint(v.size());
    for (T x : v) Varint(static_cast<uint64_t>(x));
  }
  void Bytes(std::string_view s) {
    Varint(s.size());
    out_.append(s);
  }
  const std::string& bytes() const { return out_; }
  std::string Take() { return std::move(out_); }

 private:
  void Raw(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  std::string out_;
};

class ByteReader {
 public:
  explicit ByteReader(std::string_view in) : in_(in) {}
  bool U8(uint8_t* v) {
    if (in_.empty()) return false;
    *v = static_cast<uint8_t>(in_[0]);
    in_.remove_prefix(1);
    return true;
  }
  bool U32(uint32_t* v) { return Raw(v, sizeof *v); }
  bool I64(int64_t* v) { return Raw(v, sizeof *v); }
  bool F32(float* v) { return Raw(v, sizeof *v); }
  bool F64(double* v) { return Raw(v, sizeof *v); }
  bool Varint(uint64_t* v) {
    uint64_t r = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      uint8_t b;
      if (!U8(&b)) return false;
      r |= uint64_t{b & 0x7fu} << shift;
      if (!(b & 0x80)) {
        *v = r;
        return true;
      }
    }
    return false;  // more than 10 bytes: not a varint this writer made
  }
  // A count (at most `max_count`, and never more than the bytes left, since
  // each value takes at least one), then the values, each at most `max_value`.
  template <typename T>
  bool Varints(std::vector<T>* v, uint64_t max_count, uint64_t max_value) {
    uint64_t n;
    if (!Varint(&n) || n > max_count || n > in_.size()) return false;
    v->resize(n);
    for (auto& x : *v) {
      uint64_t u;
      if (!Varint(&u) || u > max_value) return false;
      x = static_cast<T>(u);
    }
    return true;
  }
  bool Bytes(std::string* s, uint64_t max_bytes) {
    uint64_t n;
    if (!Varint(&n) || n > max_bytes || n > in_.size()) return false;
    s->assign(in_.data(), n);
    in_.remove_prefix(n);
    return true;
  }
  size_t left() const { return in_.size(); }
  bool done() const { return in_.empty(); }

 private:
  bool Raw(void* p, size_t n) {
    if (in_.size() < n) return false;
    std::memcpy(p, in_.data(), n);
    in_.remove_prefix(n);
    return true;
  }
  std::string_view in_;
};

}  // namespace voxcap
