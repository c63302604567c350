#include "storage/sqlite_util.h"

#include <cstring>

namespace voxcap {

namespace {
// What each primary result code means to a caller (see sqlite_util.h).
struct CodeMeaning {
  int rc;
  StatusCode code;
  const char* label;
};
constexpr CodeMeaning kMeanings[] = {
    {SQLITE_FULL, StatusCode::kUnavailable, "disk full: "},
    {SQLITE_IOERR, StatusCode::kUnavailable, "I/O error: "},
    {SQLITE_BUSY, StatusCode::kUnavailable, "busy: "},
    {SQLITE_LOCKED, StatusCode::kUnavailable, "busy: "},
    {SQLITE_CANTOPEN, StatusCode::kUnavailable, "cannot open: "},
    {SQLITE_READONLY, StatusCode::kFailedPrecondition, "read-only: "},
    {SQLITE_CORRUPT, StatusCode::kDataLoss, "damaged: "},
    {SQLITE_NOTADB, StatusCode::kDataLoss, "damaged: "},
};
}  // namespace

Status FromSqlite(int rc, const std::string& message) {
  for (const CodeMeaning& m : kMeanings) {
    if ((rc & 0xff) == m.rc) return Status(m.code, std::string("sqlite: ") + m.label + message);
  }
  return InternalError("sqlite: " + message);
}

Status SqlError(sqlite3* db, const std::string& what) {
  if (!db) return InternalError("sqlite: " + what + ": no connection");
  return FromSqlite(sqlite3_extended_errcode(db), what + ": " + sqlite3_errmsg(db));
}

namespace {
Status BindResult(sqlite3_stmt* s, int i, int rc) {
  if (rc == SQLITE_OK) return OkStatus();
  return FromSqlite(rc, "bind parameter " + std::to_string(i) + " of \"" +
                            std::string(sqlite3_sql(s) ? sqlite3_sql(s) : "") +
                            "\": " + sqlite3_errstr(rc));
}
}  // namespace

Status BindInt(sqlite3_stmt* s, int i, int v) {
  return BindResult(s, i, sqlite3_bind_int(s, i, v));
}
Status BindInt64(sqlite3_stmt* s, int i, int64_t v) {
  return BindResult(s, i, sqlite3_bind_int64(s, i, v));
}
Status BindDouble(sqlite3_stmt* s, int i, double v) {
  return BindResult(s, i, sqlite3_bind_double(s, i, v));
}
Status BindText(sqlite3_stmt* s, int i, const std::string& v) {
  return BindResult(s, i,
                    sqlite3_bind_text64(s, i, v.data(), v.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
}
Status BindBlob(sqlite3_stmt* s, int i, const void* data, size_t size) {
  return BindResult(s, i, sqlite3_bind_blob64(s, i, data, size, SQLITE_STATIC));
}

Status ForEachRow(sqlite3* db, sqlite3_stmt* s, const char* what,
                  const std::function<void(Row&)>& row) {
  int rc;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    Row r(s);
    row(r);
  }
  if (rc != SQLITE_DONE) return SqlError(db, what);
  return OkStatus();
}

Status Exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err); rc != SQLITE_OK) {
    const std::string m = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    return FromSqlite(sqlite3_extended_errcode(db), m);
  }
  return OkStatus();
}

StatusOr<int64_t> QueryInt(sqlite3* db, const char* sql) {
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(db, sql));
  if (sqlite3_step(st.get()) != SQLITE_ROW) return SqlError(db, sql);
  return sqlite3_column_int64(st.get(), 0);
}

std::string Row::Text() {
  const int i = i_++;
  const unsigned char* t = sqlite3_column_text(s_, i);
  return t ? std::string(reinterpret_cast<const char*>(t),
                         static_cast<size_t>(sqlite3_column_bytes(s_, i)))
           : "";
}

std::string Row::Bytes() {
  const int i = i_++;
  const void* b = sqlite3_column_blob(s_, i);
  return b ? std::string(static_cast<const char*>(b),
                         static_cast<size_t>(sqlite3_column_bytes(s_, i)))
           : "";
}

std::vector<float> Row::Floats() {
  const int i = i_++;
  const int bytes = sqlite3_column_bytes(s_, i);
  std::vector<float> out(static_cast<size_t>(bytes) / sizeof(float));
  if (!out.empty()) std::memcpy(out.data(), sqlite3_column_blob(s_, i), out.size() * sizeof(float));
  return out;
}

}  // namespace voxcap
