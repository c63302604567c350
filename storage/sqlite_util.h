// SQLite helpers the store's files share (internal to voxcap_storage):
// result codes as statuses, prepared statements, checked binds, columns.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <sqlite3.h>

#include "core/status.h"

namespace voxcap {

// The status for an SQLite result code: what can pass (disk full, I/O,
// busy) is UNAVAILABLE, a damaged file DATA_LOSS, a read-only one
// FAILED_PRECONDITION; the rest INTERNAL.
Status FromSqlite(int rc, const std::string& message);
// The connection's last error, prefixed `what`.
Status SqlError(sqlite3* db, const std::string& what);

// Checked binds: every result is looked at (SQLITE_RANGE from a wrong index,
// SQLITE_TOOBIG past the limit). Text and blobs carry their length, so a NUL
// inside a string is stored, not cut. Blobs are bound SQLITE_STATIC: the
// caller keeps them alive until the statement is stepped.
Status BindInt(sqlite3_stmt* s, int i, int v);
Status BindInt64(sqlite3_stmt* s, int i, int64_t v);
Status BindDouble(sqlite3_stmt* s, int i, double v);
Status BindText(sqlite3_stmt* s, int i, const std::string& v);
Status BindBlob(sqlite3_stmt* s, int i, const void* data, size_t size);
// The same by type, for Stmt::Run.
struct Blob {
  const void* data;
  size_t size;
};
inline Status Bind(sqlite3_stmt* s, int i, int v) { return BindInt(s, i, v); }
inline Status Bind(sqlite3_stmt* s, int i, int64_t v) { return BindInt64(s, i, v); }
inline Status Bind(sqlite3_stmt* s, int i, double v) { return BindDouble(s, i, v); }
inline Status Bind(sqlite3_stmt* s, int i, float v) { return BindDouble(s, i, v); }
inline Status Bind(sqlite3_stmt* s, int i, const std::string& v) { return BindText(s, i, v); }
inline Status Bind(sqlite3_stmt* s, int i, const Blob& v) { return BindBlob(s, i, v.data, v.size); }

// The current row's columns, read left to right (a braced initializer
// evaluates its elements in order, so `T{r.Int64(), r.Text()}` reads
// columns 0 and 1).
class Row {
 public:
  explicit Row(sqlite3_stmt* s) : s_(s) {}
  int64_t Int64() { return sqlite3_column_int64(s_, i_++); }
  int Int() { return sqlite3_column_int(s_, i_++); }
  bool Bool() { return Int() != 0; }
  double Double() { return sqlite3_column_double(s_, i_++); }
  float Float() { return static_cast<float>(Double()); }
  std::string Text();   // its whole length (a NUL inside is kept)
  std::string Bytes();  // a blob as bytes
  std::vector<float> Floats();  // a blob of floats

 private:
  sqlite3_stmt* s_;
  int i_ = 0;
};

// Steps `s` to the end, calling `row` on each row; the connection's error
// (prefixed `what`) when a step fails.
Status ForEachRow(sqlite3* db, sqlite3_stmt* s, const char* what,
                  const std::function<void(Row&)>& row);

// A prepared statement, finalized on destruction.
class Stmt {
 public:
  Stmt() = default;
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt() { sqlite3_finalize(s_); }
  Status Prepare(sqlite3* db, const char* sql) {
    sqlite3_finalize(s_);
    s_ = nullptr;
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK) return SqlError(db, sql);
    return OkStatus();
  }
  sqlite3_stmt* get() { return s_; }
  void Reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  // Binds `args` to parameters 1..N, steps once (a write: SQLITE_DONE
  // expected) and resets; the connection's error prefixed `what` otherwise.
  template <typename... Args>
  Status Run(sqlite3* db, const char* what, const Args&... args) {
    const Status bound = BindAll(args...);
    const int rc = bound.ok() ? sqlite3_step(s_) : SQLITE_DONE;
    const Status stepped = rc == SQLITE_DONE ? OkStatus() : SqlError(db, what);
    Reset();
    return bound.ok() ? stepped : bound;
  }
  // Binds `args` to parameters 1..N and calls `row` on every row of the result.
  template <typename... Args>
  Status ForEach(sqlite3* db, const char* what, const std::function<void(Row&)>& row,
                 const Args&... args) {
    Status read = BindAll(args...);
    if (read.ok()) read = ForEachRow(db, s_, what, row);
    Reset();
    return read;
  }
  // Every row of the result, each made by `read`.
  template <typename T, typename Read, typename... Args>
  StatusOr<std::vector<T>> Collect(sqlite3* db, const char* what, Read read,
                                   const Args&... args) {
    std::vector<T> out;
    VOXCAP_RETURN_IF_ERROR(ForEach(db, what, [&](Row& r) { out.push_back(read(r)); }, args...));
    return out;
  }
  // The first row of the result made by `read`; NOT_FOUND `missing` when
  // there is none.
  template <typename T, typename Read, typename... Args>
  StatusOr<T> One(sqlite3* db, const char* what, const std::string& missing, Read read,
                  const Args&... args) {
    Status bound = BindAll(args...);
    if (!bound.ok()) {
      Reset();
      return bound;
    }
    const int rc = sqlite3_step(s_);
    std::optional<T> value;
    if (rc == SQLITE_ROW) {
      Row r(s_);
      value = read(r);
    }
    Reset();
    if (rc == SQLITE_DONE) return NotFoundError(missing);
    if (rc != SQLITE_ROW) return SqlError(db, what);
    return std::move(*value);
  }

 private:
  template <typename... Args>
  Status BindAll(const Args&... args) {
    Status bound = OkStatus();
    int i = 0;
    ((bound = bound.ok() ? Bind(s_, ++i, args) : bound), ...);
    return bound;
  }

  sqlite3_stmt* s_ = nullptr;
};

Status Exec(sqlite3* db, const char* sql);
// The first column of the first row of `sql`.
StatusOr<int64_t> QueryInt(sqlite3* db, const char* sql);

}  // namespace voxcap
