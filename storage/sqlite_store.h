// The embedded default store: one SQLite file in WAL mode.
//
// - One writer thread commits queued frames in batched transactions
//   (`batch_frames` frames or `batch_ms` after the first queued one, whichever
//   comes first) with prepared statements; Append() blocks only when
//   `queue_limit` frames are waiting (backpressure, nothing is dropped).
// - Reads run on their own connection, so they never wait for a batch.
// - Faults: a failed batch (disk full, I/O error) fails only its own frames'
//   commit callbacks, so nothing unstored is ever acknowledged; Health()
//   then names the fault and the writer probes every `probe_ms` with a
//   one-row write until one commits, and health returns by itself. A file
//   that becomes read-only, or is deleted or replaced under the server, is
//   a permanent fault: every later write fails until a restart.
// - Open() refuses a read-only file (or folder), a `-shm` file it could not
//   write (SQLite would map it and die of SIGBUS), and a database another
//   process holds open through a SqliteStore (an exclusive flock on
//   "<path>.lock", which names the holder's pid).
// - The schema carries a version (PRAGMA user_version) and is migrated on
//   open; a file written by a newer voxcap is refused. `PRAGMA quick_check`
//   runs at start-up: a damaged file is a DATA_LOSS error naming the file.
//
//   auto store = SqliteStore::Open("voxcap.db", {});
//   int64_t s = *(*store)->CreateSession({.name = "demo"});
//   (*store)->Append(frame_record);
#pragma once

#include <memory>
#include <string>

#include "storage/store.h"

namespace voxcap {

struct SqliteOptions {
  int batch_frames = 30;   // commit after this many frames ...
  int batch_ms = 100;      // ... or this long after the first queued one
  int queue_limit = 1024;  // Append waits while this many frames are queued
  int probe_ms = 1000;     // while unhealthy, a test write this often
  Status Check() const;
};

class SqliteStore : public Store {
 public:
  static constexpr int kSchemaVersion = 3;
  static StatusOr<std::unique_ptr<SqliteStore>> Open(const std::string& path,
                                                     const SqliteOptions& options);
  ~SqliteStore() override;  // commits everything queued, then closes

  StatusOr<int64_t> CreateSession(const SessionRecord& s) override;
  StatusOr<SessionRecord> GetSession(int64_t id) override;
  StatusOr<std::vector<SessionRecord>> ListSessions() override;
  Status CloseSession(int64_t id) override;
  std::string Health() const override;
  using Store::Append;
  Status Append(FrameRecord frame, CommitCallback on_commit) override;
  Status Flush() override;
  StatusOr<std::vector<TrackRecord>> Tracks(int64_t session) override;
  StatusOr<std::vector<StoredPose>> Poses(int64_t session, int track, int64_t from_us,
                                          int64_t to_us, int64_t after_frame, int limit) override;
  StatusOr<std::vector<EventRecord>> Events(int64_t session, int64_t from_us,
                                            int64_t to_us) override;
  StatusOr<int64_t> FrameCount(int64_t session) override;
  StatusOr<int64_t> LastFrame(int64_t session) override;
  Status SaveCheckpoint(int64_t session, const CheckpointRecord& c) override;
  StatusOr<CheckpointRecord> Checkpoint(int64_t session) override;
  Status SaveBackground(int64_t session, const std::vector<std::string>& frame_sets) override;
  StatusOr<std::vector<std::string>> Background(int64_t session) override;
  StatusOr<std::vector<PresenceInterval>> Presence(int64_t session, int track,
                                                   int max_gap_frames) override;
  // Batches committed so far (for tests and metrics).
  int64_t batches_committed() const;

 private:
  struct Impl;
  explicit SqliteStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace voxcap
