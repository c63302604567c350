#include "storage/sqlite_store.h"

#include "storage/sqlite_schema.h"
#include "storage/sqlite_util.h"

#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <thread>

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

namespace voxcap {

Status SqliteOptions::Check() const {
  if (batch_frames < 1) return InvalidArgumentError("sqlite: batch_frames must be >= 1");
  if (batch_ms < 0) return InvalidArgumentError("sqlite: batch_ms must be >= 0");
  if (queue_limit < 1) return InvalidArgumentError("sqlite: queue_limit must be >= 1");
  if (probe_ms < 1) return InvalidArgumentError("sqlite: probe_ms must be >= 1");
  return OkStatus();
}

struct SqliteStore::Impl {
  std::string path;
  SqliteOptions options;
  sqlite3* writer = nullptr;
  sqlite3* reader = nullptr;
  std::mutex write_mu;  // the writer connection
  std::mutex read_mu;   // the reader connection
  Stmt ins_frame, ins_pose, upsert_track, ins_event, upsert_checkpoint;

  std::mutex mu;  // queue state
  std::condition_variable cv, space, done;
  struct Queued {
    FrameRecord frame;
    CommitCallback on_commit;
  };
  std::deque<Queued> queue;
  int64_t appended = 0, committed = 0, batches = 0;
  bool stop = false;
  bool flush_requested = false;  // commit without waiting for a full batch
  Status error;                  // a permanent fault: every later write returns it
  Status last_batch;             // the newest batch's outcome (Flush reports it)
  std::string health;            // empty = writable; else the fault (see Health())
  std::thread thread;
  // The file as opened, to notice it deleted or replaced; the lock file.
  dev_t dev = 0;
  ino_t ino = 0;
  int lock_fd = -1;

  ~Impl() {
    {
      std::lock_guard<std::mutex> l(mu);
      stop = true;
    }
    cv.notify_all();
    if (thread.joinable()) thread.join();
    sqlite3_close_v2(writer);
    sqlite3_close_v2(reader);
    if (lock_fd >= 0) close(lock_fd);
  }

  // The path still names the file that was opened.
  Status CheckFile() const {
    struct stat st {};
    if (stat(path.c_str(), &st) != 0) {
      return FailedPreconditionError("sqlite: " + path +
                                     " was deleted while the server ran; "
                                     "nothing more can be stored (restart the server)");
    }
    if (st.st_dev != dev || st.st_ino != ino) {
      return FailedPreconditionError("sqlite: " + path +
                                     " was replaced while the server ran; "
                                     "nothing more can be stored (restart the server)");
    }
    return OkStatus();
  }

  // One transaction; rolled back on any failure (a failed COMMIT leaves it open).
  template <typename F>
  Status Transaction(F body) {
    std::lock_guard<std::mutex> l(write_mu);
    VOXCAP_RETURN_IF_ERROR(CheckFile());
    Status s = Exec(writer, "BEGIN IMMEDIATE");
    if (s.ok()) s = body();
    if (s.ok()) s = Exec(writer, "COMMIT");
    if (!s.ok() && !sqlite3_get_autocommit(writer)) static_cast<void>(Exec(writer, "ROLLBACK"));
    return s;
  }

  // The one integer `sql` (an aggregate over `session`) reads.
  StatusOr<int64_t> ReadInt(const char* sql, int64_t session) {
    std::lock_guard<std::mutex> l(read_mu);
    Stmt st;
    VOXCAP_RETURN_IF_ERROR(st.Prepare(reader, sql));
    return st.One<int64_t>(reader, sql, std::string(sql) + ": no row",
                           [](Row& r) { return r.Int64(); }, session);
  }

  // A one-row write: can the file be written now?
  Status Probe() {
    return Transaction([&] {
      const int64_t now = std::chrono::duration_cast<std::chrono::microseconds>(
                              std::chrono::system_clock::now().time_since_epoch())
                              .count();
      const std::string sql =
          "INSERT OR REPLACE INTO heartbeat VALUES (1, " + std::to_string(now) + ")";
      return Exec(writer, sql.c_str());
    });
  }

  // A failure is permanent when the file is read-only, damaged, deleted or
  // replaced; otherwise (disk full, I/O) the writer probes until it passes.
  static bool Permanent(const Status& s) {
    return s.code() == StatusCode::kFailedPrecondition || s.code() == StatusCode::kDataLoss;
  }
  void Record(const Status& s) {  // with mu held
    last_batch = s;
    if (s.ok()) {
      health.clear();
    } else {
      health = s.message();
      if (Permanent(s) && error.ok()) error = s;
    }
  }

  Status PrepareWriter() {
    VOXCAP_RETURN_IF_ERROR(
        ins_frame.Prepare(writer, "INSERT OR REPLACE INTO frames VALUES (?1, ?2, ?3, ?4, ?5)"));
    VOXCAP_RETURN_IF_ERROR(ins_pose.Prepare(
        writer, "INSERT OR REPLACE INTO poses VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"));
    VOXCAP_RETURN_IF_ERROR(upsert_track.Prepare(
        writer,
        "INSERT INTO tracks VALUES (?1, ?2, ?3, ?3, ?4, ?4, 1, ?5) "
        "ON CONFLICT (session, track) DO UPDATE SET "
        "first_frame = min(first_frame, excluded.first_frame), "
        "last_frame = max(last_frame, excluded.last_frame), "
        "first_us = min(first_us, excluded.first_us), last_us = max(last_us, excluded.last_us), "
        "frames = frames + 1, height_m = max(height_m, excluded.height_m)"));
    VOXCAP_RETURN_IF_ERROR(
        ins_event.Prepare(writer,
                          "INSERT INTO events (session, frame, timestamp_us, kind, track, other) "
                          "VALUES (?1, ?2, ?3, ?4, ?5, ?6)"));
    VOXCAP_RETURN_IF_ERROR(upsert_checkpoint.Prepare(
        writer, "INSERT OR REPLACE INTO checkpoints VALUES (?1, ?2, ?3, ?4)"));
    return OkStatus();
  }

  // With write_mu held (inside Transaction).
  Status WriteCheckpoint(int64_t session, int64_t frame, int64_t timestamp_us,
                         const std::string& state) {
    return upsert_checkpoint.Run(writer, "write checkpoint", session, frame, timestamp_us,
                                 Blob{state.data(), state.size()});
  }

  Status WriteOne(const FrameRecord& f) {
    VOXCAP_RETURN_IF_ERROR(
        ins_frame.Run(writer, "insert frame", f.session, f.frame, f.timestamp_us,
                      static_cast<int>(f.poses.size()),
                      f.timings_json.empty() ? std::string("{}") : f.timings_json));
    for (const PoseRecord& p : f.poses) {
      VOXCAP_RETURN_IF_ERROR(
          ins_pose.Run(writer, "insert pose", f.session, p.track, f.frame, f.timestamp_us,
                       Blob{p.joints.data(), p.joints.size() * sizeof(float)},
                       Blob{p.confidence.data(), p.confidence.size() * sizeof(float)},
                       p.centroid[0], p.centroid[1], p.centroid[2], p.voxels));
      // Height: the highest joint (head top) above the floor.
      float top = 0;
      for (size_t j = 2; j < p.joints.size(); j += 3) top = std::max(top, p.joints[j]);
      VOXCAP_RETURN_IF_ERROR(upsert_track.Run(writer, "update track", f.session, p.track, f.frame,
                                              f.timestamp_us, top));
    }
    for (const EventRecord& e : f.events) {
      VOXCAP_RETURN_IF_ERROR(ins_event.Run(writer, "insert event", f.session, e.frame,
                                           e.timestamp_us, e.kind, e.track, e.other));
    }
    return OkStatus();
  }

  Status Commit(const std::vector<Queued>& batch) {
    return Transaction([&] {
      for (const Queued& q : batch) VOXCAP_RETURN_IF_ERROR(WriteOne(q.frame));
      // Only each session's newest checkpoint of the batch is written: it
      // replaces the others anyway.
      std::map<int64_t, const FrameRecord*> newest;
      for (const Queued& q : batch) {
        if (!q.frame.checkpoint.empty()) newest[q.frame.session] = &q.frame;
      }
      for (const auto& [session, f] : newest) {
        VOXCAP_RETURN_IF_ERROR(WriteCheckpoint(session, f->frame, f->timestamp_us, f->checkpoint));
      }
      return OkStatus();
    });
  }

  void Run() {
    using Clock = std::chrono::steady_clock;
    std::unique_lock<std::mutex> l(mu);
    while (true) {
      // Idle: every probe_ms the file is checked (deleted, replaced?), and
      // while a passing fault lasts, a test write shows when it is over.
      if (!cv.wait_for(l, std::chrono::milliseconds(options.probe_ms),
                       [&] { return stop || !queue.empty(); })) {
        if (!error.ok()) continue;
        const bool faulty = !health.empty();
        l.unlock();
        Status s = faulty ? Probe() : CheckFile();
        l.lock();
        if (faulty || !s.ok()) Record(s);
        continue;
      }
      if (queue.empty() && stop) return;
      // Wait for a full batch, the batch deadline, a flush or the stop.
      const auto deadline = Clock::now() + std::chrono::milliseconds(options.batch_ms);
      cv.wait_until(l, deadline, [&] {
        return stop || flush_requested || static_cast<int>(queue.size()) >= options.batch_frames;
      });
      std::vector<Queued> batch;
      while (!queue.empty() && static_cast<int>(batch.size()) < options.batch_frames) {
        batch.push_back(std::move(queue.front()));
        queue.pop_front();
      }
      space.notify_all();
      l.unlock();
      Status s = error.ok() ? Commit(batch) : error;
      for (const Queued& q : batch) {
        if (q.on_commit) q.on_commit(s);
      }
      l.lock();
      Record(s);
      committed += static_cast<int64_t>(batch.size());
      ++batches;
      if (queue.empty()) flush_requested = false;
      done.notify_all();
    }
  }
};

SqliteStore::SqliteStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SqliteStore::~SqliteStore() = default;

StatusOr<std::unique_ptr<SqliteStore>> SqliteStore::Open(const std::string& path,
                                                         const SqliteOptions& options) {
  VOXCAP_RETURN_IF_ERROR(options.Check());
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->options = options;
  // One server per database: an exclusive lock on "<path>.lock" (a file of
  // its own, so closing it never drops SQLite's own locks on the database).
  const std::string lock_path = path + ".lock";
  impl->lock_fd = open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (impl->lock_fd < 0) {
    return FailedPreconditionError("sqlite: cannot create " + lock_path + ": " +
                                   std::strerror(errno) + " (is the folder read-only?)");
  }
  if (flock(impl->lock_fd, LOCK_EX | LOCK_NB) != 0) {
    char holder[32] = {};
    static_cast<void>(pread(impl->lock_fd, holder, sizeof holder - 1, 0));
    return FailedPreconditionError("sqlite: " + path + " is in use by another voxcap server (pid " +
                                   std::string(holder, strcspn(holder, "\n")) +
                                   "); one server per database");
  }
  const std::string pid = std::to_string(getpid()) + "\n";
  if (ftruncate(impl->lock_fd, 0) != 0 || pwrite(impl->lock_fd, pid.data(), pid.size(), 0) < 0) {
    return FailedPreconditionError("sqlite: cannot write " + lock_path + ": " +
                                   std::strerror(errno));
  }
  // A -shm file SQLite cannot write would be mapped read-only, and the first
  // write to it kills the process (SIGBUS): refuse it here instead.
  const std::string shm = path + "-shm";
  if (access(shm.c_str(), F_OK) == 0) {
    const int fd = open(shm.c_str(), O_RDWR | O_CLOEXEC);
    if (fd < 0) {
      return FailedPreconditionError("sqlite: " + shm + " cannot be written (" +
                                     std::strerror(errno) +
                                     "); fix its permissions or remove it while no server runs");
    }
    close(fd);
  }
  if (sqlite3_open_v2(path.c_str(), &impl->writer, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE,
                      nullptr) != SQLITE_OK) {
    return UnavailableError("sqlite: cannot open " + path + ": " + sqlite3_errmsg(impl->writer));
  }
  if (sqlite3_db_readonly(impl->writer, "main") == 1) {
    return FailedPreconditionError("sqlite: " + path +
                                   " is read-only; the server needs to write it");
  }
  sqlite3_busy_timeout(impl->writer, 5000);
  // A file that is not a database fails on its first read.
  StatusOr<int64_t> version = QueryInt(impl->writer, "PRAGMA user_version");
  if (!version.ok()) {
    return DataLossError(path + " is not a voxcap database (" + version.status().message() + ")");
  }
  StatusOr<int64_t> ok_check =
      QueryInt(impl->writer, "SELECT quick_check = 'ok' FROM pragma_quick_check");
  if (!ok_check.ok() || *ok_check != 1) {
    return DataLossError(path + ": PRAGMA quick_check failed; the file is damaged");
  }
  if (*version > kSchemaVersion) {
    return FailedPreconditionError(path + ": schema version " + std::to_string(*version) +
                                   " was written by a newer voxcap (this one knows " +
                                   std::to_string(kSchemaVersion) + ")");
  }
  VOXCAP_RETURN_IF_ERROR(Exec(impl->writer, "PRAGMA journal_mode = WAL"));
  VOXCAP_RETURN_IF_ERROR(Exec(impl->writer, "PRAGMA synchronous = NORMAL"));
  VOXCAP_RETURN_IF_ERROR(Exec(impl->writer, "PRAGMA foreign_keys = ON"));
  static_assert(kNumMigrations == kSchemaVersion, "one migration per schema version");
  for (int64_t v = *version; v < kSchemaVersion; ++v) {
    VOXCAP_RETURN_IF_ERROR(Exec(impl->writer, "BEGIN IMMEDIATE"));
    Status s = Exec(impl->writer, kMigrations[v]);
    const std::string bump = "PRAGMA user_version = " + std::to_string(v + 1);
    if (s.ok()) s = Exec(impl->writer, bump.c_str());
    if (!s.ok()) {
      static_cast<void>(Exec(impl->writer, "ROLLBACK"));
      return s.WithPrefix(path + ": migrating the schema to version " + std::to_string(v + 1));
    }
    VOXCAP_RETURN_IF_ERROR(Exec(impl->writer, "COMMIT"));
  }
  struct stat st {};
  if (stat(path.c_str(), &st) != 0)
    return UnavailableError("sqlite: " + path + ": " + std::strerror(errno));
  impl->dev = st.st_dev;
  impl->ino = st.st_ino;
  // Writable now? (A read-only file or folder, or a full disk, is refused
  // here rather than at the first frame.)
  if (Status w = impl->Probe(); !w.ok()) {
    return Status(w.code() == StatusCode::kDataLoss ? w.code() : StatusCode::kFailedPrecondition,
                  path + " cannot be written: " + w.message());
  }
  VOXCAP_RETURN_IF_ERROR(impl->PrepareWriter());
  if (sqlite3_open_v2(path.c_str(), &impl->reader, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    return UnavailableError("sqlite: cannot open " + path +
                            " for reading: " + sqlite3_errmsg(impl->reader));
  }
  sqlite3_busy_timeout(impl->reader, 5000);
  Impl* raw = impl.get();
  impl->thread = std::thread([raw] { raw->Run(); });
  return std::unique_ptr<SqliteStore>(new SqliteStore(std::move(impl)));
}

StatusOr<int64_t> SqliteStore::CreateSession(const SessionRecord& r) {
  std::lock_guard<std::mutex> l(impl_->write_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(impl_->writer,
                                    "INSERT INTO sessions (name, created_us, rig, options, closed) "
                                    "VALUES (?1, ?2, ?3, ?4, 0)"));
  VOXCAP_RETURN_IF_ERROR(BindText(st.get(), 1, r.name));
  const int64_t now = r.created_us ? r.created_us
                                   : std::chrono::duration_cast<std::chrono::microseconds>(
                                         std::chrono::system_clock::now().time_since_epoch())
                                         .count();
  VOXCAP_RETURN_IF_ERROR(BindInt64(st.get(), 2, now));
  VOXCAP_RETURN_IF_ERROR(BindText(st.get(), 3, r.rig));
  VOXCAP_RETURN_IF_ERROR(
      BindText(st.get(), 4, r.options_json.empty() ? std::string("{}") : r.options_json));
  if (sqlite3_step(st.get()) != SQLITE_DONE) return SqlError(impl_->writer, "create session");
  return sqlite3_last_insert_rowid(impl_->writer);
}

namespace {
SessionRecord ReadSession(Row& r) {
  return SessionRecord{.id = r.Int64(), .name = r.Text(), .created_us = r.Int64(),
                       .rig = r.Text(), .options_json = r.Text(), .closed = r.Bool()};
}
}  // namespace

StatusOr<SessionRecord> SqliteStore::GetSession(int64_t id) {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(impl_->reader, "SELECT * FROM sessions WHERE id = ?1"));
  return st.One<SessionRecord>(impl_->reader, "get session",
                               "session " + std::to_string(id) + " does not exist", ReadSession,
                               id);
}

StatusOr<std::vector<SessionRecord>> SqliteStore::ListSessions() {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(impl_->reader, "SELECT * FROM sessions ORDER BY id"));
  return st.Collect<SessionRecord>(impl_->reader, "list sessions", ReadSession);
}

Status SqliteStore::CloseSession(int64_t id) {
  VOXCAP_RETURN_IF_ERROR(Flush());
  std::lock_guard<std::mutex> l(impl_->write_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(impl_->writer, "UPDATE sessions SET closed = 1 WHERE id = ?1"));
  VOXCAP_RETURN_IF_ERROR(BindInt64(st.get(), 1, id));
  if (sqlite3_step(st.get()) != SQLITE_DONE) return SqlError(impl_->writer, "close session");
  if (sqlite3_changes(impl_->writer) == 0) {
    return NotFoundError("session " + std::to_string(id) + " does not exist");
  }
  return OkStatus();
}

Status SqliteStore::Append(FrameRecord frame, CommitCallback on_commit) {
  std::unique_lock<std::mutex> l(impl_->mu);
  if (!impl_->error.ok()) return impl_->error;
  impl_->space.wait(
      l, [&] { return static_cast<int>(impl_->queue.size()) < impl_->options.queue_limit; });
  impl_->queue.push_back({std::move(frame), std::move(on_commit)});
  ++impl_->appended;
  impl_->cv.notify_all();
  return OkStatus();
}

Status SqliteStore::Flush() {
  std::unique_lock<std::mutex> l(impl_->mu);
  const int64_t target = impl_->appended;
  impl_->flush_requested = true;
  impl_->cv.notify_all();
  impl_->done.wait(l, [&] { return impl_->committed >= target; });
  if (!impl_->error.ok()) return impl_->error;
  return impl_->last_batch;
}

std::string SqliteStore::Health() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->health;
}

int64_t SqliteStore::batches_committed() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->batches;
}

StatusOr<std::vector<TrackRecord>> SqliteStore::Tracks(int64_t session) {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(
      st.Prepare(impl_->reader, "SELECT * FROM tracks WHERE session = ?1 ORDER BY track"));
  return st.Collect<TrackRecord>(
      impl_->reader, "tracks",
      [](Row& r) {
        return TrackRecord{.session = r.Int64(), .track = r.Int(), .first_frame = r.Int64(),
                           .last_frame = r.Int64(), .first_us = r.Int64(), .last_us = r.Int64(),
                           .frames = r.Int64(), .height_m = r.Float()};
      },
      session);
}

StatusOr<std::vector<StoredPose>> SqliteStore::Poses(int64_t session, int track, int64_t from_us,
                                                     int64_t to_us, int64_t after_frame,
                                                     int limit) {
  if (limit <= 0) return InvalidArgumentError("poses: limit must be > 0");
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(
      impl_->reader,
      "SELECT frame, timestamp_us, track, joints, confidence, cx, cy, cz, voxels FROM poses "
      "WHERE session = ?1 AND track = ?2 AND timestamp_us BETWEEN ?3 AND ?4 AND frame > ?5 "
      "ORDER BY frame LIMIT ?6"));
  return st.Collect<StoredPose>(
      impl_->reader, "poses",
      [](Row& r) {
        return StoredPose{.frame = r.Int64(), .timestamp_us = r.Int64(),
                          .pose = {.track = r.Int(), .joints = r.Floats(), .confidence = r.Floats(),
                                   .centroid = {r.Float(), r.Float(), r.Float()},
                                   .voxels = r.Int()}};
      },
      session, track, from_us, to_us, after_frame, limit);
}

StatusOr<std::vector<EventRecord>> SqliteStore::Events(int64_t session, int64_t from_us,
                                                       int64_t to_us) {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(
      impl_->reader,
      "SELECT frame, timestamp_us, kind, track, other FROM events "
      "WHERE session = ?1 AND timestamp_us BETWEEN ?2 AND ?3 ORDER BY timestamp_us, id"));
  return st.Collect<EventRecord>(
      impl_->reader, "events",
      [](Row& r) {
        return EventRecord{.frame = r.Int64(), .timestamp_us = r.Int64(), .kind = r.Text(),
                           .track = r.Int(), .other = r.Int()};
      },
      session, from_us, to_us);
}

StatusOr<int64_t> SqliteStore::FrameCount(int64_t session) {
  return impl_->ReadInt("SELECT count(*) FROM frames WHERE session = ?1", session);
}

StatusOr<int64_t> SqliteStore::LastFrame(int64_t session) {
  return impl_->ReadInt("SELECT coalesce(max(frame), -1) FROM frames WHERE session = ?1",
                        session);
}

Status SqliteStore::SaveCheckpoint(int64_t session, const CheckpointRecord& c) {
  {
    std::lock_guard<std::mutex> l(impl_->mu);
    if (!impl_->error.ok()) return impl_->error;
  }
  return impl_->Transaction(
      [&] { return impl_->WriteCheckpoint(session, c.frame, c.timestamp_us, c.state); });
}

StatusOr<CheckpointRecord> SqliteStore::Checkpoint(int64_t session) {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(
      impl_->reader, "SELECT frame, timestamp_us, state FROM checkpoints WHERE session = ?1"));
  return st.One<CheckpointRecord>(
      impl_->reader, "read checkpoint", "session " + std::to_string(session) + " has no checkpoint",
      [](Row& r) {
        return CheckpointRecord{.frame = r.Int64(), .timestamp_us = r.Int64(), .state = r.Bytes()};
      },
      session);
}

Status SqliteStore::SaveBackground(int64_t session, const std::vector<std::string>& frame_sets) {
  {
    std::lock_guard<std::mutex> l(impl_->mu);
    if (!impl_->error.ok()) return impl_->error;
  }
  return impl_->Transaction([&] {
    Stmt del, ins;
    VOXCAP_RETURN_IF_ERROR(
        del.Prepare(impl_->writer, "DELETE FROM background_frames WHERE session = ?1"));
    VOXCAP_RETURN_IF_ERROR(BindInt64(del.get(), 1, session));
    if (sqlite3_step(del.get()) != SQLITE_DONE)
      return SqlError(impl_->writer, "replace background");
    VOXCAP_RETURN_IF_ERROR(ins.Prepare(
        impl_->writer, "INSERT INTO background_frames (session, data) VALUES (?1, ?2)"));
    for (const std::string& f : frame_sets) {
      VOXCAP_RETURN_IF_ERROR(BindInt64(ins.get(), 1, session));
      VOXCAP_RETURN_IF_ERROR(BindBlob(ins.get(), 2, f.data(), f.size()));
      const int rc = sqlite3_step(ins.get());
      ins.Reset();
      if (rc != SQLITE_DONE) return SqlError(impl_->writer, "store background");
    }
    return OkStatus();
  });
}

StatusOr<std::vector<std::string>> SqliteStore::Background(int64_t session) {
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(st.Prepare(
      impl_->reader, "SELECT data FROM background_frames WHERE session = ?1 ORDER BY id"));
  return st.Collect<std::string>(impl_->reader, "read background",
                                 [](Row& r) { return r.Bytes(); }, session);
}

StatusOr<std::vector<PresenceInterval>> SqliteStore::Presence(int64_t session, int track,
                                                              int max_gap_frames) {
  if (max_gap_frames < 0) return InvalidArgumentError("presence: max_gap_frames must be >= 0");
  std::lock_guard<std::mutex> l(impl_->read_mu);
  Stmt st;
  VOXCAP_RETURN_IF_ERROR(
      st.Prepare(impl_->reader,
                 "SELECT track, frame, timestamp_us FROM poses "
                 "WHERE session = ?1 AND (?2 = 0 OR track = ?2) ORDER BY track, frame"));
  std::vector<PresenceInterval> out;
  VOXCAP_RETURN_IF_ERROR(st.ForEach(
      impl_->reader, "presence",
      [&](Row& r) {
        const int t = r.Int();
        const int64_t f = r.Int64(), us = r.Int64();
        if (out.empty() || out.back().track != t ||
            f - out.back().last_frame > max_gap_frames + 1) {
          out.push_back({t, f, f, us, us, 0});
        }
        PresenceInterval& p = out.back();
        p.last_frame = f;
        p.last_us = us;
        ++p.frames;
      },
      session, track));
  return out;
}

}  // namespace voxcap
