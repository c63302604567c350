// The SQLite store's schema as migration steps (docs/storage.md): version
// i + 1 of a database is made by running kMigrations[i] on version i.
// Internal to voxcap_storage.
#pragma once

namespace voxcap {

// Version 1 of the schema. Later versions add migration steps after it.
constexpr const char* kSchemaV1 = R"sql(
CREATE TABLE sessions (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  created_us INTEGER NOT NULL,
  rig TEXT NOT NULL,
  options TEXT NOT NULL,
  closed INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE frames (
  session INTEGER NOT NULL REFERENCES sessions(id),
  frame INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  people INTEGER NOT NULL,
  timings TEXT NOT NULL,
  PRIMARY KEY (session, frame)
) WITHOUT ROWID;
CREATE TABLE tracks (
  session INTEGER NOT NULL REFERENCES sessions(id),
  track INTEGER NOT NULL,
  first_frame INTEGER NOT NULL, last_frame INTEGER NOT NULL,
  first_us INTEGER NOT NULL, last_us INTEGER NOT NULL,
  frames INTEGER NOT NULL,
  height_m REAL NOT NULL,
  PRIMARY KEY (session, track)
) WITHOUT ROWID;
CREATE TABLE poses (
  session INTEGER NOT NULL REFERENCES sessions(id),
  track INTEGER NOT NULL,
  frame INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  joints BLOB NOT NULL,       -- float32 x y z per joint
  confidence BLOB NOT NULL,   -- float32 per joint
  cx REAL NOT NULL, cy REAL NOT NULL, cz REAL NOT NULL,
  voxels INTEGER NOT NULL,
  PRIMARY KEY (session, track, frame)
) WITHOUT ROWID;
CREATE INDEX poses_by_time ON poses (session, track, timestamp_us);
CREATE TABLE events (
  id INTEGER PRIMARY KEY,
  session INTEGER NOT NULL REFERENCES sessions(id),
  frame INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  kind TEXT NOT NULL,
  track INTEGER NOT NULL,
  other INTEGER NOT NULL
);
CREATE INDEX events_by_time ON events (session, timestamp_us);
)sql";

// Version 2: a one-row table the writer rewrites to test that the file can
// be written (at start-up, and while a fault lasts).
constexpr const char* kSchemaV2 = R"sql(
CREATE TABLE heartbeat (id INTEGER PRIMARY KEY, at_us INTEGER NOT NULL);
)sql";

// Version 3: what a session needs to be resumed after a restart: its newest
// pipeline checkpoint, and the empty-room frame sets its background model
// was built from (opaque to the store).
constexpr const char* kSchemaV3 = R"sql(
CREATE TABLE checkpoints (
  session INTEGER PRIMARY KEY REFERENCES sessions(id),
  frame INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  state BLOB NOT NULL
);
CREATE TABLE background_frames (
  id INTEGER PRIMARY KEY,
  session INTEGER NOT NULL REFERENCES sessions(id),
  data BLOB NOT NULL
);
CREATE INDEX background_by_session ON background_frames (session, id);
)sql";

inline constexpr const char* kMigrations[] = {kSchemaV1, kSchemaV2, kSchemaV3};
inline constexpr int kNumMigrations = static_cast<int>(sizeof(kMigrations) / sizeof(kMigrations[0]));

}  // namespace voxcap
