// One in-process service for the fuzzers that drive the server's own code:
// a real SQLite file in a temporary folder, the session manager, the HTTP
// front end (listening on a free loopback port, but driven through
// HttpServer::Respond), and one session on the small rig with a background,
// so that routes and frame sets reach real data; a second session on the
// same rig for keypoint frame sets (a session takes one kind or the other).
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "server/http_server.h"
#include "server/session_manager.h"
#include "storage/sqlite_store.h"
#include "tests/small_rig.h"

namespace voxcap {

struct FuzzService {
  std::filesystem::path dir;
  Metrics metrics;
  std::unique_ptr<SqliteStore> store;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<HttpServer> http;
  std::shared_ptr<LiveSession> live, keypoint_live;
  int64_t session_id = 0, keypoint_session_id = 0;

  static FuzzService& Get() {
    static FuzzService* s = [] {
      auto* f = new FuzzService;
      f->dir = std::filesystem::temp_directory_path() / ("voxcap_fuzz_" + std::to_string(getpid()));
      std::filesystem::create_directories(f->dir / "web");
      std::FILE* page = std::fopen((f->dir / "web" / "index.html").c_str(), "w");
      if (page) {
        std::fputs("<html></html>", page);
        std::fclose(page);
      }
      // Commit each frame within a millisecond: every input waits for its
      // result, and a result waits for its commit (the default 100 ms batch
      // window made frameset_fuzz run ~1,000 inputs in 20 s; this, ~220,000).
      SqliteOptions so;
      so.batch_ms = 1;
      auto store = SqliteStore::Open((f->dir / "fuzz.db").string(), so);
      if (!store.ok()) std::abort();
      f->store = std::move(*store);
      ServerLimits limits;
      limits.max_sessions = 4;
      f->sessions = std::make_unique<SessionManager>(f->store.get(), nullptr, limits, &f->metrics);
      pb::CreateSessionRequest r;
      r.set_name("fuzz");
      r.set_rig(SmallRigYaml());
      auto created = f->sessions->Create(r);
      if (!created.ok()) std::abort();
      f->session_id = created->id();
      f->live = *f->sessions->Live(f->session_id);
      pb::FrameSet bg;
      bg.set_session_id(f->session_id);
      for (int c = 0; c < 2; ++c) bg.add_views()->set_jpeg(SmallJpeg());
      if (!f->live->SetBackground({bg, bg}).ok()) std::abort();
      r.set_name("fuzz keypoints");
      created = f->sessions->Create(r);
      if (!created.ok()) std::abort();
      f->keypoint_session_id = created->id();
      f->keypoint_live = *f->sessions->Live(f->keypoint_session_id);
      HttpOptions ho;
      ho.address = "127.0.0.1:0";
      ho.web_root = (f->dir / "web").string();
      ho.token = "fuzz-token";
      ho.max_body_bytes = 1 << 20;
      auto http = HttpServer::Start(ho, f->sessions.get());
      if (!http.ok()) std::abort();
      f->http = std::move(*http);
      std::atexit([] { std::filesystem::remove_all(Get().dir); });
      return f;
    }();
    return *s;
  }
};

}  // namespace voxcap
