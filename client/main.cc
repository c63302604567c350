// voxcap: the command-line client (docs/client.md).
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

#include <CLI/CLI.hpp>
#include <google/protobuf/util/json_util.h>

#include "client/client.h"
#include "client/dataset_source.h"
#include "core/stats.h"
#include "pipeline/geometry/rig.h"
#include "io/files.h"

namespace voxcap {
namespace {

int Fail(const Status& s) {
  std::cerr << "voxcap: " << s.ToString() << "\n";
  return 1;
}

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  static_cast<void>(google::protobuf::util::MessageToJsonString(m, &out, o));
  return out;
}

const char* StateName(pb::SessionState s) {
  switch (s) {
    case pb::SESSION_OPEN: return "open";
    case pb::SESSION_CLOSED: return "closed";
    case pb::SESSION_INTERRUPTED: return "interrupted";
    default: return "?";
  }
}

// "x,y,z,voxel,nx,ny,nz": min corner (m), voxel size (m), voxels per axis;
// or "auto" / "auto:<voxel m>": the floor region every camera of `rig` sees,
// 2 m high (30 mm voxels unless given).
Status ParseVolume(const std::string& text, const Rig& rig, pb::Volume* out) {
  if (text == "auto" || text.rfind("auto:", 0) == 0) {
    double voxel = 0.03;
    if (text.size() > 5) {
      try {
        voxel = std::stod(text.substr(5));
      } catch (const std::exception&) {
        return InvalidArgumentError("--volume " + text + ": expected auto:<voxel size in metres>");
      }
    }
    VOXCAP_ASSIGN_OR_RETURN(Volume v, VolumeSeenByAllCameras(rig, voxel));
    out->Clear();
    for (int k = 0; k < 3; ++k) {
      out->add_min_corner(v.min_corner[k]);
      out->add_dims(v.dims[k]);
    }
    out->set_voxel_size(v.voxel_size);
    std::cout << "volume: min (" << v.min_corner.x() << ", " << v.min_corner.y() << ", 0) m, "
              << v.dims.x() << "x" << v.dims.y() << "x" << v.dims.z() << " voxels of "
              << v.voxel_size * 1000 << " mm" << std::endl;
    return OkStatus();
  }
  std::vector<double> v;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) return InvalidArgumentError("--volume: \"" + item + "\" is not a number");
    } catch (const std::exception&) {
      return InvalidArgumentError("--volume: \"" + item + "\" is not a number");
    }
  }
  if (v.size() != 7) {
    return InvalidArgumentError("--volume: expected x,y,z,voxel,nx,ny,nz (7 numbers), got " +
                                std::to_string(v.size()));
  }
  out->Clear();
  for (int k = 0; k < 3; ++k) out->add_min_corner(v[k]);
  out->set_voxel_size(v[3]);
  for (int k = 4; k < 7; ++k) out->add_dims(static_cast<int32_t>(v[k]));
  return OkStatus();
}

// "csv" -> EXPORT_CSV: the API's enum names are the list of formats.
StatusOr<pb::ExportFormat> ParseFormat(const std::string& f) {
  std::string upper = "EXPORT_";
  for (char ch : f) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  pb::ExportFormat out = pb::EXPORT_FORMAT_UNSPECIFIED;
  if (f.empty() || !pb::ExportFormat_Parse(upper, &out) || out == pb::EXPORT_FORMAT_UNSPECIFIED) {
    return InvalidArgumentError("--format " + f + ": expected csv, jsonl, trc or bvh");
  }
  return out;
}

struct UploadArgs {
  std::string source, name, pace = "capture", volume, keypoints;
  int64_t session = 0;
  int frames = -1, queue_depth = 0;
  bool close = false, drop_oldest = false, quiet = false;
  bool with_images = false;  // --keypoints beside the dataset's images: the hybrid mode
};

// Keypoint frame sets, one JSON FrameSet per line (docs/api.md, "Keypoint
// frame sets"; what a 2D detector client writes). Blank lines are skipped;
// a line that is not a FrameSet is an error naming the line.
class KeypointLines {
 public:
  static StatusOr<std::unique_ptr<KeypointLines>> Open(const std::string& path) {
    auto k = std::unique_ptr<KeypointLines>(new KeypointLines);
    k->in_.open(path);
    if (!k->in_) return NotFoundError("--keypoints " + path + ": cannot be read");
    k->path_ = path;
    // The frame sets to send, for the progress line: the non-blank lines.
    for (std::string line; std::getline(k->in_, line);)
      k->count_ += line.find_first_not_of(" \t\r") != std::string::npos;
    k->in_.clear();
    k->in_.seekg(0);
    return k;
  }
  int count() const { return count_; }
  // False at the end or on an error (then status() says which).
  bool Next(pb::FrameSet* fs) {
    // A line longer than the largest message a server takes by default is
    // refused before it is parsed.
    constexpr size_t kMaxLine = size_t{64} << 20;
    std::string line;
    while (std::getline(in_, line)) {
      ++line_no_;
      if (line.size() > kMaxLine) {
        status_ = InvalidArgumentError(Where() + ": longer than 64 MiB");
        return false;
      }
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      fs->Clear();
      google::protobuf::util::JsonParseOptions o;
      const auto st = google::protobuf::util::JsonStringToMessage(line, fs, o);
      if (!st.ok()) {
        status_ = InvalidArgumentError(Where() + ": not a FrameSet in JSON (" + std::string(st.message()) + ")");
        return false;
      }
      return true;
    }
    return false;
  }
  const Status& status() const { return status_; }

 private:
  KeypointLines() = default;
  std::string Where() const { return path_ + " line " + std::to_string(line_no_); }
  std::ifstream in_;
  std::string path_;
  int64_t line_no_ = 0;
  int count_ = 0;
  Status status_;
};

int Upload(VoxcapClient& c, const UploadArgs& a) {
  if (a.pace != "capture" && a.pace != "max") {
    return Fail(InvalidArgumentError("--pace " + a.pace + ": expected capture or max"));
  }
  StatusOr<std::unique_ptr<Dataset>> ds = Dataset::Open(a.source);
  if (!ds.ok()) return Fail(ds.status());
  Dataset& d = **ds;
  std::unique_ptr<KeypointLines> keypoints;
  if (a.with_images && a.keypoints.empty())
    return Fail(InvalidArgumentError("--with-images needs --keypoints (the detections to send beside the images)"));
  if (!a.keypoints.empty()) {
    StatusOr<std::unique_ptr<KeypointLines>> k = KeypointLines::Open(a.keypoints);
    if (!k.ok()) return Fail(k.status());
    keypoints = std::move(*k);
  }
  int64_t session = a.session;
  // An existing session goes on where it stopped: resumed if the server was
  // restarted, frames up to its last one skipped, its background kept.
  int64_t after = -1;
  bool need_background = true;
  if (session != 0) {
    StatusOr<pb::Session> s = c.GetSession(session);
    if (!s.ok()) return Fail(s.status());
    if (s->state() == pb::SESSION_INTERRUPTED) {
      s = c.ResumeSession(session);
      if (!s.ok()) return Fail(s.status());
      std::cout << "session " << session << " resumed after frame " << s->last_frame() << std::endl;
    }
    after = s->last_frame();
    need_background = !s->has_background();
  } else {
    StatusOr<pb::CreateSessionRequest> req = SessionRequestFor(d, a.name);
    if (!req.ok()) return Fail(req.status());
    if (a.drop_oldest) req->mutable_options()->set_overflow(pb::OVERFLOW_DROP_OLDEST);
    req->mutable_options()->set_queue_depth(a.queue_depth);
    if (!a.volume.empty()) {
      Status v = ParseVolume(a.volume, d.rig(), req->mutable_volume());
      if (!v.ok()) return Fail(v);
    }
    StatusOr<pb::Session> s = c.CreateSession(*req);
    if (!s.ok()) return Fail(s.status());
    session = s->id();
    std::cout << "session " << session << " (" << s->name() << ", " << s->cameras_size()
              << " cameras)" << std::endl;
  }
  if (need_background && d.num_background_frames() > 0 && (!keypoints || a.with_images)) {
    StatusOr<std::vector<pb::FrameSet>> bg = DatasetBackground(d, 100);
    if (!bg.ok()) return Fail(bg.status());
    StatusOr<pb::BackgroundSummary> b = c.UploadBackground(session, *bg);
    if (!b.ok()) return Fail(b.status());
    std::cout << "background: " << b->frames() << " frame sets" << std::endl;
  }
  const int available = keypoints ? keypoints->count() : d.num_frames();
  const int total = a.frames > 0 ? std::min(a.frames, available) : available;
  int next = 0;
  Status read_error;
  const bool tty = isatty(fileno(stderr));
  auto last_print = std::chrono::steady_clock::now();
  std::vector<double> latencies;
  int people = 0;
  int64_t errors = 0;
  const auto start = std::chrono::steady_clock::now();
  StreamOptions so;
  so.capture_pace = a.pace == "capture";
  StatusOr<StreamStats> st = c.Stream(
      session,
      [&](pb::FrameSet* fs) {
        while (keypoints && next < total) {  // the file's frame sets instead of the dataset's images
          if (!keypoints->Next(fs)) {
            read_error = keypoints->status();
            return false;
          }
          ++next;
          if (fs->frame() <= after) continue;
          if (a.with_images) {
            // The hybrid mode: the dataset's images of the line's frame, its
            // detections beside them.
            if (fs->frame() < 0 || fs->frame() >= d.num_frames()) {
              read_error = InvalidArgumentError("--keypoints line for frame " + std::to_string(fs->frame()) +
                                                ": the dataset has frames 0 to " + std::to_string(d.num_frames() - 1));
              return false;
            }
            if (fs->views_size() != static_cast<int>(d.rig().cameras.size())) {
              read_error = InvalidArgumentError("--keypoints line for frame " + std::to_string(fs->frame()) + " has " +
                                                std::to_string(fs->views_size()) + " views, the dataset's rig " +
                                                std::to_string(d.rig().cameras.size()));
              return false;
            }
            pb::FrameSet images;
            read_error = DatasetFrameSet(d, static_cast<int>(fs->frame()), &images);
            if (!read_error.ok()) return false;
            for (int v = 0; v < images.views_size(); ++v)
              *images.mutable_views(v)->mutable_detections() = std::move(*fs->mutable_views(v)->mutable_detections());
            images.set_timestamp_us(fs->timestamp_us());
            *fs = std::move(images);
          }
          return true;
        }
        while (!keypoints && next < total) {
          read_error = DatasetFrameSet(d, next++, fs);
          if (!read_error.ok()) return false;
          if (fs->frame() > after) return true;
        }
        return false;
      },
      [&](const pb::FrameResult& r, double latency) {
        latencies.push_back(latency);
        people = r.people_size();
        if (r.has_error()) {
          ++errors;
          if (errors <= 5) std::cerr << "\nframe " << r.frame() << ": " << r.error().message() << "\n";
        }
        const auto now = std::chrono::steady_clock::now();
        if (a.quiet || now - last_print < std::chrono::milliseconds(250)) return;
        last_print = now;
        const double secs = std::chrono::duration<double>(now - start).count();
        std::fprintf(stderr, "%supload: %zu/%d frames  %.1f fps  latency p50 %.0f ms p99 %.0f ms  people %d  errors %lld%s",
                     tty ? "\r" : "", latencies.size(), total, latencies.size() / std::max(secs, 1e-9),
                     Percentile(latencies, 0.5), Percentile(latencies, 0.99), people,
                     static_cast<long long>(errors), tty ? "   " : "\n");  // NOLINT(runtime/int)
      },
      so);
  if (!a.quiet && tty) std::fprintf(stderr, "\n");
  if (!read_error.ok()) return Fail(keypoints ? read_error : read_error.WithPrefix(a.source));
  if (!st.ok()) return Fail(st.status());
  std::printf("uploaded %lld frame sets: %lld results, %lld errors, %lld dropped, %.1f fps, latency p50 %.1f ms p99 %.1f ms\n",
              static_cast<long long>(st->sent), static_cast<long long>(st->results),  // NOLINT
              static_cast<long long>(st->errors), static_cast<long long>(st->dropped),  // NOLINT
              st->Fps(), Percentile(st->latency_ms, 0.5), Percentile(st->latency_ms, 0.99));
  if (a.close) {
    StatusOr<pb::Session> s = c.CloseSession(session);
    if (!s.ok()) return Fail(s.status());
    std::printf("session %lld closed: %lld frames stored\n", static_cast<long long>(session),  // NOLINT
                static_cast<long long>(s->frames_stored()));  // NOLINT
  }
  return errors > 0 ? 2 : 0;
}

}  // namespace
}  // namespace voxcap

int main(int argc, char** argv) {
  using namespace voxcap;  // NOLINT(build/namespaces)
  CLI::App app{"voxcap: client of the voxcap capture server"};
  app.require_subcommand(1);
  ClientOptions co;
  app.add_option("--server", co.server, "server's gRPC address")->capture_default_str();
  app.add_option("--token", co.token, "API token (or set VOXCAP_TOKEN)");

  std::string rig_path, name, volume;
  int64_t id = 0;
  int track = 0, max_gap = 0, queue_depth = 0;
  int64_t from_us = 0, to_us = 0;
  bool drop_oldest = false, no_skeletons = false;
  std::string format = "csv", output;

  CLI::App* create = app.add_subcommand("create", "create a session from a rig file");
  create->add_option("--rig", rig_path, "rig file (YAML or JSON, with a volume)")->required();
  create->add_option("--name", name, "session name");
  create->add_flag("--drop-oldest", drop_oldest, "drop the oldest queued frame sets instead of slowing the client");
  create->add_option("--queue-depth", queue_depth, "frame sets queued before the pipeline (0 = server default)");
  create->add_flag("--no-skeletons", no_skeletons, "tracks and events only");
  create->add_option("--volume", volume,
                     "capture volume x,y,z,voxel,nx,ny,nz (metres; overrides the rig's), or auto[:voxel]");

  app.add_subcommand("sessions", "list the sessions");
  CLI::App* get = app.add_subcommand("session", "show one session (JSON)");
  get->add_option("id", id)->required();
  CLI::App* close = app.add_subcommand("close", "close a session (drains and stores its frames)");
  close->add_option("id", id)->required();
  CLI::App* resume = app.add_subcommand("resume", "resume a session interrupted by a server restart");
  resume->add_option("id", id)->required();

  UploadArgs ua;
  CLI::App* upload = app.add_subcommand(
      "upload", "stream a dataset (studio directory or video manifest) through a session");
  upload->add_option("source", ua.source, "dataset directory or manifest .yaml")->required();
  upload->add_option("--session", ua.session,
                     "an existing session, continued after its last frame (resumed if interrupted; "
                     "default: create one from the dataset's rig)");
  upload->add_option("--name", ua.name, "name of the session created");
  upload->add_option("--pace", ua.pace, "capture: send at the capture timestamps; max: as fast as possible")
      ->capture_default_str();
  upload->add_option("--frames", ua.frames, "send only the first N frames");
  upload->add_flag("--close", ua.close, "close the session afterwards");
  upload->add_flag("--drop-oldest", ua.drop_oldest, "created session drops the oldest frames when behind");
  upload->add_option("--queue-depth", ua.queue_depth, "created session's queue depth");
  upload->add_option("--volume", ua.volume,
                     "created session's volume x,y,z,voxel,nx,ny,nz (overrides the rig's), or auto[:voxel]");
  upload->add_flag("--quiet", ua.quiet, "no progress line");
  upload->add_option("--keypoints", ua.keypoints,
                     "send the 2D detections of this file instead of the dataset's images: one JSON FrameSet per "
                     "line, views with detections only (docs/api.md); the dataset gives the rig, no background "
                     "is sent");
  upload->add_flag("--with-images", ua.with_images,
                   "with --keypoints: send each line's detections beside the dataset's images of its frame (the "
                   "hybrid mode, recommended for real cameras; the background is sent too)");

  CLI::App* tracks = app.add_subcommand("tracks", "the people of a session");
  tracks->add_option("id", id)->required();
  CLI::App* poses = app.add_subcommand("poses", "poses of one track (JSON lines)");
  poses->add_option("id", id)->required();
  poses->add_option("track", track)->required();
  poses->add_option("--from-us", from_us, "from this capture time");
  poses->add_option("--to-us", to_us, "to this capture time");
  CLI::App* presence = app.add_subcommand("presence", "when each person was there");
  presence->add_option("id", id)->required();
  presence->add_option("--track", track, "one track (default all)");
  presence->add_option("--max-gap", max_gap, "bridge gaps of up to this many frames")->capture_default_str();
  CLI::App* events = app.add_subcommand("events", "enter, leave and contact events");
  events->add_option("id", id)->required();
  CLI::App* exp = app.add_subcommand("export", "export poses as csv, jsonl, trc or bvh");
  exp->add_option("id", id)->required();
  exp->add_option("--format", format, "csv, jsonl (all tracks or one), trc, bvh (one track)")
      ->capture_default_str();
  exp->add_option("--track", track, "one track (required for trc and bvh)");
  exp->add_option("-o,--output", output, "output file (default: the server's suggested name)");

  CLI11_PARSE(app, argc, argv);
  if (co.token.empty()) {
    if (const char* t = std::getenv("VOXCAP_TOKEN")) co.token = t;
  }
  StatusOr<std::unique_ptr<VoxcapClient>> client = VoxcapClient::Connect(co);
  if (!client.ok()) return Fail(client.status());
  VoxcapClient& c = **client;

  if (*create) {
    StatusOr<std::vector<uint8_t>> bytes = ReadFileBytes(rig_path);
    if (!bytes.ok()) return Fail(bytes.status());
    pb::CreateSessionRequest r;
    r.set_name(name.empty() ? rig_path : name);
    r.set_rig(std::string(bytes->begin(), bytes->end()));
    const bool json = rig_path.size() > 5 && rig_path.substr(rig_path.size() - 5) == ".json";
    r.set_rig_format(json ? "json" : "yaml");
    if (drop_oldest) r.mutable_options()->set_overflow(pb::OVERFLOW_DROP_OLDEST);
    r.mutable_options()->set_queue_depth(queue_depth);
    r.mutable_options()->set_no_skeletons(no_skeletons);
    if (!volume.empty()) {
      StatusOr<Rig> rig = ReadRig(rig_path);
      if (!rig.ok()) return Fail(rig.status());
      Status v = ParseVolume(volume, *rig, r.mutable_volume());
      if (!v.ok()) return Fail(v);
    }
    StatusOr<pb::Session> s = c.CreateSession(r);
    if (!s.ok()) return Fail(s.status());
    std::cout << s->id() << "\n";
    return 0;
  }
  if (app.got_subcommand("sessions")) {
    StatusOr<std::vector<pb::Session>> all = c.ListSessions();
    if (!all.ok()) return Fail(all.status());
    std::printf("%6s  %-12s  %-24s  %8s  %8s\n", "id", "state", "name", "cameras", "stored");
    for (const pb::Session& s : *all) {
      std::printf("%6lld  %-12s  %-24s  %8d  %8lld\n", static_cast<long long>(s.id()),  // NOLINT
                  StateName(s.state()), s.name().c_str(), s.cameras_size(),
                  static_cast<long long>(s.frames_stored()));  // NOLINT
    }
    return 0;
  }
  if (*get || *close || *resume) {
    StatusOr<pb::Session> s = *get ? c.GetSession(id) : *close ? c.CloseSession(id) : c.ResumeSession(id);
    if (!s.ok()) return Fail(s.status());
    std::cout << Json(*s) << "\n";
    return 0;
  }
  if (*upload) return Upload(c, ua);
  if (*tracks) {
    StatusOr<std::vector<pb::Track>> t = c.Tracks(id);
    if (!t.ok()) return Fail(t.status());
    std::printf("%6s  %10s  %10s  %8s  %8s\n", "track", "first", "last", "frames", "height");
    for (const pb::Track& x : *t) {
      std::printf("%6d  %10lld  %10lld  %8lld  %7.2fm\n", x.id(), static_cast<long long>(x.first_frame()),  // NOLINT
                  static_cast<long long>(x.last_frame()), static_cast<long long>(x.frames()), x.height_m());  // NOLINT
    }
    return 0;
  }
  if (*poses) {
    StatusOr<std::vector<pb::StoredPose>> p = c.Poses(id, track, from_us, to_us);
    if (!p.ok()) return Fail(p.status());
    for (const pb::StoredPose& x : *p) std::cout << Json(x) << "\n";
    return 0;
  }
  if (*presence) {
    StatusOr<std::vector<pb::Presence>> p = c.Presence(id, track, max_gap);
    if (!p.ok()) return Fail(p.status());
    std::printf("%6s  %10s  %10s  %8s  %10s\n", "track", "first", "last", "frames", "seconds");
    for (const pb::Presence& x : *p) {
      std::printf("%6d  %10lld  %10lld  %8lld  %10.2f\n", x.track(), static_cast<long long>(x.first_frame()),  // NOLINT
                  static_cast<long long>(x.last_frame()), static_cast<long long>(x.frames()),  // NOLINT
                  (x.last_us() - x.first_us()) / 1e6);
    }
    return 0;
  }
  if (*events) {
    StatusOr<std::vector<pb::Event>> e = c.Events(id);
    if (!e.ok()) return Fail(e.status());
    for (const pb::Event& x : *e) {
      std::printf("frame %6lld  %-14s  track %d%s\n", static_cast<long long>(x.frame()),  // NOLINT
                  x.kind().c_str(), x.track(),
                  x.other() ? (" with " + std::to_string(x.other())).c_str() : "");
    }
    return 0;
  }
  if (*exp) {
    StatusOr<pb::ExportFormat> f = ParseFormat(format);
    if (!f.ok()) return Fail(f.status());
    std::ostringstream buf;
    StatusOr<std::string> fname = c.Export(id, track, *f, buf);
    if (!fname.ok()) return Fail(fname.status());
    const std::string path = output.empty() ? *fname : output;
    const std::string data = buf.str();
    Status w = WriteFileAtomic(path, data.data(), data.size());
    if (!w.ok()) return Fail(w);
    std::cout << path << " (" << data.size() << " bytes)\n";
    return 0;
  }
  return 0;
}
