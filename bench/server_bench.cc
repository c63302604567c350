// End-to-end benchmark of the service (docs/performance.md): the real
// voxcap-server binary and this client on one machine over loopback gRPC,
// the two-person studio scene, 8 VGA JPEG views per frame set.
//
//   build/bench/server_bench [--frames 180] [--rounds 3] [--json out.json]
//
// Per round (a fresh session each):
//   max pace      frame sets sent as fast as the server takes them
//                 (backpressure): sustained fps, upload-to-result latency;
//   capture pace  sent at the scene's 30 fps: whether the server keeps up,
//                 and latency when it is not saturated.
// With --viewers N, also the fan-out: max-pace rounds with N WebSocket
// viewers on the session against rounds with none, alternating in one run
// (the uploader's fps and the server's CPU per frame set, with and without).
// Also: the server's CPU time per frame set (from /proc, client excluded)
// as a ratio to JPEG-decoding the same 8 views on one core, measured in the
// same run; and the poses per second the server committed to SQLite.
#include <algorithm>
#include <utility>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <CLI/CLI.hpp>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "client/client.h"
#include "bench/eval_report.h"
#include "tests/support/studio_recording.h"
#include "pipeline/codec/codec.h"
#include "tests/server_process.h"

namespace voxcap {
namespace {

using Clock = std::chrono::steady_clock;

// utime + stime of a process, seconds.
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t close = s.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(s.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

struct Run {
  double fps = 0, p50 = 0, p99 = 0, cpu_ms_per_frame = 0, poses_per_s = 0;
  int64_t results = 0, errors = 0, poses = 0;
  std::vector<double> stage[6];  // per result: decode, segment, carve, label, pose, queue (ms)
};

constexpr const char* kStages[6] = {"decode", "segment", "carve", "label", "pose", "queue"};

// N live viewers of one session: WebSocket clients on one I/O thread that
// read every message (and count them) as a browser would.
class Viewers {
 public:
  Status Open(int http_port, int64_t session, int n) {
    namespace websocket = boost::beast::websocket;
    for (int v = 0; v < n; ++v) {
      auto ws = std::make_unique<websocket::stream<boost::asio::ip::tcp::socket>>(ioc_);
      boost::system::error_code ec;
      ws->next_layer().connect({boost::asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(http_port)}, ec);
      if (!ec) ws->handshake("127.0.0.1", "/v1/sessions/" + std::to_string(session) + "/live", ec);
      if (ec) return UnavailableError("viewer " + std::to_string(v) + ": " + ec.message());
      sockets_.push_back(std::move(ws));
    }
    counts_.assign(sockets_.size(), 0);
    buffers_.resize(sockets_.size());
    for (size_t v = 0; v < sockets_.size(); ++v) Read(v);
    thread_ = std::thread([this] { ioc_.run(); });
    return OkStatus();
  }
  // Closes every viewer; the messages each got.
  std::vector<int64_t> Close() {
    boost::asio::post(ioc_, [this] {
      for (auto& ws : sockets_) {
        boost::system::error_code ec;
        ws->next_layer().close(ec);
      }
    });
    if (thread_.joinable()) thread_.join();
    return counts_;
  }

 private:
  void Read(size_t v) {
    sockets_[v]->async_read(buffers_[v], [this, v](boost::system::error_code ec, size_t) {
      if (ec) return;
      ++counts_[v];
      buffers_[v].consume(buffers_[v].size());
      Read(v);
    });
  }
  boost::asio::io_context ioc_;
  std::vector<std::unique_ptr<boost::beast::websocket::stream<boost::asio::ip::tcp::socket>>> sockets_;
  std::vector<boost::beast::flat_buffer> buffers_;
  std::vector<int64_t> counts_;
  std::thread thread_;
};

// `viewers` > 0: that many live WebSocket viewers watch the session (HTTP on `http_port`).
StatusOr<Run> Stream(VoxcapClient& c, const StudioRecording& rec, int frames, bool capture_pace,
                     pid_t server_pid, int viewers = 0, int http_port = 0, int64_t* viewer_messages = nullptr) {
  pb::CreateSessionRequest req = rec.SessionRequest(capture_pace ? "bench capture pace" : "bench max pace");
  VOXCAP_ASSIGN_OR_RETURN(pb::Session s, c.CreateSession(req));
  VOXCAP_RETURN_IF_ERROR(c.UploadBackground(s.id(), rec.Background()).status());
  Viewers watching;
  if (viewers > 0) VOXCAP_RETURN_IF_ERROR(watching.Open(http_port, s.id(), viewers));
  int next = 0;
  Run run;
  const double cpu0 = ProcessCpuSeconds(server_pid);
  StreamOptions so;
  so.capture_pace = capture_pace;
  VOXCAP_ASSIGN_OR_RETURN(StreamStats st, c.Stream(
      s.id(), [&](pb::FrameSet* fs) {
        if (next >= frames) return false;
        *fs = rec.FrameSet(next++);
        return true;
      },
      [&](const pb::FrameResult& r, double) {
        for (const pb::Person& p : r.people()) run.poses += p.joints_size() > 0;
        const pb::StageTimings& t = r.timings();
        const double ms[6] = {t.decode_ms(), t.segment_ms(), t.carve_ms(), t.label_ms(), t.pose_ms(), t.queue_ms()};
        for (int k = 0; k < 6; ++k) run.stage[k].push_back(ms[k]);
      },
      so));
  const double cpu = ProcessCpuSeconds(server_pid) - cpu0;
  VOXCAP_RETURN_IF_ERROR(c.CloseSession(s.id()).status());
  if (viewers > 0) {
    std::vector<int64_t> got = watching.Close();
    if (viewer_messages) *viewer_messages = *std::min_element(got.begin(), got.end());
  }
  run.results = st.results;
  run.errors = st.errors;
  run.fps = st.Fps();
  run.p50 = Percentile(st.latency_ms, 0.5);
  run.p99 = Percentile(st.latency_ms, 0.99);
  run.cpu_ms_per_frame = 1000 * cpu / std::max<int64_t>(1, st.results);
  run.poses_per_s = st.seconds > 0 ? run.poses / st.seconds : 0;
  return run;
}

// Median single-core time to decode one frame set's 8 JPEG views.
double DecodeMsPerFrameSet(const StudioRecording& rec, int frames) {
  std::vector<double> ms;
  for (int f = 0; f < frames; ++f) {
    const auto t0 = Clock::now();
    for (const std::string& j : rec.frames[f]) {
      StatusOr<cv::Mat> m = DecodeJpeg(reinterpret_cast<const uint8_t*>(j.data()), j.size());
      if (!m.ok()) std::abort();
    }
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  return Median(ms);
}

int Main(int argc, char** argv) {
  int frames = 180, rounds = 3, window = -1, viewers = 0;
  std::string json_path, scene = std::string(VOXCAP_SOURCE_DIR) + "/scenes/demo.yaml";
  CLI::App app{"voxcap end-to-end benchmark: server + client over loopback gRPC"};
  app.add_option("--frames", frames, "frame sets per round")->capture_default_str();
  app.add_option("--rounds", rounds, "rounds (medians are reported)")->capture_default_str();
  app.add_option("--scene", scene, "studio scene")->capture_default_str();
  app.add_option("--json", json_path, "write the figures as JSON here");
  app.add_option("--grpc-window-bytes", window, "passed to the server (default: the server's)");
  app.add_option("--viewers", viewers, "also measure the fan-out to this many WebSocket viewers (0 = off)");
  CLI11_PARSE(app, argc, argv);

  std::fprintf(stderr, "rendering %d frame sets of %s ...\n", frames, scene.c_str());
  StatusOr<StudioRecording> rec = RenderRecording(scene, frames, 20);
  if (!rec.ok()) {
    std::fprintf(stderr, "%s\n", rec.status().ToString().c_str());
    return 1;
  }
  frames = static_cast<int>(rec->frames.size());
  size_t bytes = 0;
  for (const auto& f : rec->frames)
    for (const auto& v : f) bytes += v.size();

  const std::string db = (std::filesystem::temp_directory_path() /
                          ("voxcap_server_bench_" + std::to_string(::getpid()) + ".db")).string();
  ServerProcess server;
  std::vector<std::string> server_args = {"--db", db, "--http", viewers > 0 ? "127.0.0.1:0" : ""};
  if (viewers > 0) server_args.insert(server_args.end(), {"--max-subscribers", std::to_string(viewers)});
  if (window >= 0) server_args.insert(server_args.end(), {"--grpc-window-bytes", std::to_string(window)});
  Status started = server.Start(server_args);
  if (!started.ok()) {
    std::fprintf(stderr, "%s\n", started.ToString().c_str());
    return 1;
  }
  ClientOptions co;
  co.server = server.address();
  auto c = VoxcapClient::Connect(co);
  if (!c.ok()) return 1;

  std::vector<double> max_fps, max_p50, max_p99, cpu, cap_fps, cap_p50, cap_p99, poses_s, decode;
  std::vector<double> stage_ms[6];  // capture pace: each stage's own time, unqueued
  for (int r = 0; r < rounds; ++r) {
    // The decode baseline in the same time window as each round.
    decode.push_back(DecodeMsPerFrameSet(*rec, std::min(frames, 60)));
    StatusOr<Run> m = Stream(**c, *rec, frames, false, server.pid());
    StatusOr<Run> p = m.ok() ? Stream(**c, *rec, frames, true, server.pid()) : m;
    if (!m.ok() || !p.ok()) {
      std::fprintf(stderr, "%s\n", (!m.ok() ? m : p).status().ToString().c_str());
      return 1;
    }
    if (m->errors || p->errors) std::fprintf(stderr, "warning: %lld frame errors\n",
                                             static_cast<long long>(m->errors + p->errors));  // NOLINT
    std::fprintf(stderr,
                 "round %d: max pace %.1f fps (p50 %.0f ms, p99 %.0f ms), capture pace %.1f fps "
                 "(p50 %.1f ms, p99 %.1f ms), server CPU %.1f ms/frame, decode %.1f ms/frame set\n",
                 r + 1, m->fps, m->p50, m->p99, p->fps, p->p50, p->p99, m->cpu_ms_per_frame,
                 decode.back());
    max_fps.push_back(m->fps);
    max_p50.push_back(m->p50);
    max_p99.push_back(m->p99);
    cpu.push_back(m->cpu_ms_per_frame);
    poses_s.push_back(m->poses_per_s);
    cap_fps.push_back(p->fps);
    cap_p50.push_back(p->p50);
    cap_p99.push_back(p->p99);
    for (int k = 0; k < 6; ++k) stage_ms[k].push_back(Median(p->stage[k]));
  }
  // Fan-out: rounds with and without viewers, alternating which goes first.
  std::vector<double> alone_fps, watched_fps, alone_cpu, watched_cpu;
  std::vector<double> delivered;  // fraction of results the slowest viewer got
  for (int r = 0; viewers > 0 && r < rounds; ++r) {
    for (int k = 0; k < 2; ++k) {
      const bool watched = (k == 0) == (r % 2 == 1);
      int64_t got = 0;
      StatusOr<Run> run = Stream(**c, *rec, frames, false, server.pid(), watched ? viewers : 0, server.http_port(), &got);
      if (!run.ok()) {
        std::fprintf(stderr, "%s\n", run.status().ToString().c_str());
        return 1;
      }
      (watched ? watched_fps : alone_fps).push_back(run->fps);
      (watched ? watched_cpu : alone_cpu).push_back(run->cpu_ms_per_frame);
      if (watched) delivered.push_back(static_cast<double>(got) / std::max<int64_t>(1, run->results));
      std::fprintf(stderr, "fan-out round %d: %s %.1f fps, server CPU %.1f ms/frame\n", r + 1,
                   watched ? (std::to_string(viewers) + " viewers").c_str() : "no viewers", run->fps,
                   run->cpu_ms_per_frame);
    }
  }
  server.Kill(SIGTERM);
  std::filesystem::remove(db);
  std::filesystem::remove(db + "-wal");
  std::filesystem::remove(db + "-shm");

  const double cpu_ms = Median(cpu), dec_ms = Median(decode);
  std::printf("voxcap end to end: %d frame sets x 8 VGA JPEG views (%.1f KB per frame set), 2 people, "
              "%d rounds, medians\n", frames, bytes / 1024.0 / frames, rounds);
  std::printf("  max pace:      %.1f fps sustained, upload-to-result latency p50 %.0f ms, p99 %.0f ms\n",
              Median(max_fps), Median(max_p50), Median(max_p99));
  std::printf("  capture pace:  %.1f fps (scene 30 fps), latency p50 %.1f ms, p99 %.1f ms\n",
              Median(cap_fps), Median(cap_p50), Median(cap_p99));
  std::printf("  server CPU:    %.1f ms per frame set = %.2fx JPEG-decoding its 8 views (%.1f ms, one core)\n",
              cpu_ms, cpu_ms / dec_ms, dec_ms);
  std::printf("  stages (capture pace, median ms, wall, each on both cores):");
  for (int k = 0; k < 6; ++k) std::printf(" %s %.2f", kStages[k], Median(stage_ms[k]));
  std::printf("\n  storage:       %.0f poses/s committed at max pace\n", Median(poses_s));
  std::printf("  target >= 30 fps: %s\n", Median(max_fps) >= 30 ? "met" : "NOT met");
  const double fanout_cost = viewers > 0 ? 1 - Median(watched_fps) / Median(alone_fps) : 0;
  if (viewers > 0) {
    std::printf("  fan-out:       %d WebSocket viewers: %.1f fps vs %.1f fps without (%.1f%% of the uploader's fps; "
                "target <= 5%%: %s), server CPU %.1f vs %.1f ms/frame, slowest viewer got %.0f%% of the results\n",
                viewers, Median(watched_fps), Median(alone_fps), 100 * fanout_cost, fanout_cost <= 0.05 ? "met" : "NOT met",
                Median(watched_cpu), Median(alone_cpu), 100 * Median(delivered));
  }
  if (!json_path.empty()) {
    nlohmann::json j = {{"frames", frames},
                        {"rounds", rounds},
                        {"max_pace_fps", Median(max_fps)},
                        {"max_pace_latency_ms", {{"p50", Median(max_p50)}, {"p99", Median(max_p99)}}},
                        {"capture_pace_fps", Median(cap_fps)},
                        {"capture_pace_latency_ms", {{"p50", Median(cap_p50)}, {"p99", Median(cap_p99)}}},
                        {"server_cpu_ms_per_frame", cpu_ms},
                        {"jpeg_decode_ms_per_frame_set", dec_ms},
                        {"cpu_to_decode_ratio", cpu_ms / dec_ms},
                        {"poses_committed_per_s", Median(poses_s)},
                        {"stage_ms_capture_pace", {{"decode", Median(stage_ms[0])}, {"segment", Median(stage_ms[1])},
                                                   {"carve", Median(stage_ms[2])}, {"label", Median(stage_ms[3])},
                                                   {"pose", Median(stage_ms[4])}, {"queue", Median(stage_ms[5])}}},
                        {"per_round", {{"max_fps", max_fps}, {"capture_fps", cap_fps}, {"cpu_ms", cpu}}}};
    if (viewers > 0) {
      j["fanout"] = {{"viewers", viewers},
                     {"fps_with", Median(watched_fps)},
                     {"fps_without", Median(alone_fps)},
                     {"fps_cost", fanout_cost},
                     {"server_cpu_ms_with", Median(watched_cpu)},
                     {"server_cpu_ms_without", Median(alone_cpu)},
                     {"slowest_viewer_delivered", Median(delivered)},
                     {"per_round", {{"with", watched_fps}, {"without", alone_fps}}}};
    }
    std::ofstream(json_path) << j.dump(2) << "\n";
  }
  return 0;
}

}  // namespace
}  // namespace voxcap

int main(int argc, char** argv) { return voxcap::Main(argc, argv); }
