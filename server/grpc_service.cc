#include "server/grpc_service.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <optional>
#include <thread>

#include <boost/asio/post.hpp>
#include <grpcpp/support/method_handler.h>

#include "storage/export.h"
#include "server/log.h"

namespace voxcap {

grpc::Status ToGrpc(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  LogFailure("grpc_error", s);
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), s.message());
}

bool TokenMatches(const std::string& presented, const std::string& expected) {
  // Constant time in the presented token's content (not its length).
  unsigned diff = presented.size() != expected.size();
  for (size_t i = 0; i < presented.size(); ++i) {
    diff |= static_cast<unsigned char>(presented[i]) ^
            static_cast<unsigned char>(i < expected.size() ? expected[i] : 0);
  }
  return diff == 0;
}

Status StreamLimits::Check() const {
  if (max_streams < 1) return InvalidArgumentError("--max-streams is " + std::to_string(max_streams) + " (at least 1)");
  if (idle_timeout_ms < 1) {
    return InvalidArgumentError("--stream-idle-ms is " + std::to_string(idle_timeout_ms) + " (at least 1)");
  }
  return OkStatus();
}

CaptureService::CaptureService(SessionManager* sessions, std::string token, StreamLimits limits)
    : sessions_(sessions), token_(std::move(token)), limits_(limits) {
  // The generated service adds its methods in the proto's order, so a
  // method's index is its index in the service descriptor.
  const google::protobuf::ServiceDescriptor* service =
      pb::FrameSet::descriptor()->file()->FindServiceByName("Capture");
  auto index = [&](const char* name) { return service->FindMethodByName(name)->index(); };
  using grpc::ByteBuffer;
  using grpc::internal::BidiStreamingHandler;
  MarkMethodStreamed(index("UploadBackground"),
                     new BidiStreamingHandler<CaptureService, ByteBuffer, pb::BackgroundSummary>(
                         &CaptureService::UploadBackgroundBytes, this));
  pool_ = std::make_unique<boost::asio::thread_pool>(2);
  reaper_ = std::thread([this] { ReapIdle(); });
}

void CaptureService::Post(std::function<void()> f) { boost::asio::post(*pool_, std::move(f)); }

namespace {

// Reads a stream's messages as FrameSets: false at the end of the stream,
// or with `error` set when a message cannot be parsed.
template <typename Stream>
class FrameSetReader {
 public:
  explicit FrameSetReader(Stream* s) : stream_(s) {}
  bool Next(pb::FrameSet* fs) {
    grpc::ByteBuffer bytes;
    if (!stream_->Read(&bytes)) return false;
    ++count_;
    fs->Clear();
    const grpc::Status parsed = grpc::SerializationTraits<pb::FrameSet>::Deserialize(&bytes, fs);
    if (!parsed.ok()) {
      error_ = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                            "message " + std::to_string(count_) +
                                " of the stream is not a FrameSet (it cannot be parsed); the stream ends there");
      return false;
    }
    return true;
  }
  const grpc::Status& error() const { return error_; }

 private:
  Stream* stream_;
  int64_t count_ = 0;
  grpc::Status error_;
};

}  // namespace

CaptureService::~CaptureService() {
  {
    std::lock_guard<std::mutex> l(streams_mu_);
    stopping_ = true;
  }
  streams_cv_.notify_all();
  reaper_.join();
  pool_->join();
}

StatusOr<std::unique_ptr<CaptureService::StreamSlot>> CaptureService::OpenStream(grpc::ServerContextBase* c,
                                                                                 bool idle_reaped) {
  std::lock_guard<std::mutex> l(streams_mu_);
  if (static_cast<int>(streams_.size()) >= limits_.max_streams) {
    sessions_->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
    return ResourceExhaustedError(std::to_string(streams_.size()) +
                                  " streams are open (the server's limit); try again later");
  }
  streams_.push_front({c, idle_reaped, std::make_shared<std::atomic<int64_t>>(SteadyNowNs())});
  return std::make_unique<StreamSlot>(this, streams_.begin());
}

void CaptureService::ReapIdle() {
  std::unique_lock<std::mutex> l(streams_mu_);
  while (!stopping_) {
    streams_cv_.wait_for(l, std::chrono::milliseconds(std::clamp(limits_.idle_timeout_ms / 4, 10, 1000)));
    const int64_t now = SteadyNowNs();
    for (Open& o : streams_) {
      const int64_t idle_ms = (now - o.last_active_ns->load(std::memory_order_relaxed)) / 1000000;
      if (o.idle_reaped && idle_ms > limits_.idle_timeout_ms) {
        o.idle_reaped = false;  // cancelled once
        o.context->TryCancel();
      }
    }
  }
}

grpc::Status CaptureService::Authorize(grpc::ServerContextBase* c) const {
  if (token_.empty()) return grpc::Status::OK;
  const auto& md = c->client_metadata();
  auto it = md.find("authorization");
  if (it != md.end()) {
    const std::string v(it->second.data(), it->second.size());
    const std::string prefix = "Bearer ";
    if (v.compare(0, prefix.size(), prefix) == 0 && TokenMatches(v.substr(prefix.size()), token_)) {
      return grpc::Status::OK;
    }
    sessions_->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "the API token does not match");
  }
  sessions_->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      "this server needs an API token: send the metadata \"authorization: Bearer <token>\"");
}

#define VOXCAP_AUTHORIZE(ctx)                        \
  do {                                               \
    grpc::Status auth_status_ = Authorize(ctx);      \
    if (!auth_status_.ok()) return auth_status_;     \
  } while (0)

// Runs `f` returning StatusOr<T> and moves its value into *out.
template <typename T, typename F>
grpc::Status Reply(T* out, F f) {
  StatusOr<T> r = f();
  if (!r.ok()) return ToGrpc(r.status());
  *out = std::move(*r);
  return grpc::Status::OK;
}

grpc::Status CaptureService::CreateSession(grpc::ServerContext* c, const pb::CreateSessionRequest* r,
                                           pb::Session* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Create(*r); });
}

grpc::Status CaptureService::GetSession(grpc::ServerContext* c, const pb::GetSessionRequest* r,
                                        pb::Session* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Get(r->session_id()); });
}

grpc::Status CaptureService::ListSessions(grpc::ServerContext* c, const pb::ListSessionsRequest*,
                                          pb::ListSessionsResponse* out) {
  VOXCAP_AUTHORIZE(c);
  StatusOr<std::vector<pb::Session>> all = sessions_->List();
  if (!all.ok()) return ToGrpc(all.status());
  for (pb::Session& s : *all) *out->add_sessions() = std::move(s);
  return grpc::Status::OK;
}

grpc::Status CaptureService::CloseSession(grpc::ServerContext* c, const pb::CloseSessionRequest* r,
                                          pb::Session* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Close(r->session_id()); });
}

grpc::Status CaptureService::ResumeSession(grpc::ServerContext* c, const pb::ResumeSessionRequest* r,
                                           pb::Session* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Resume(r->session_id()); });
}

grpc::Status CaptureService::UploadBackgroundBytes(
    grpc::ServerContext* c, grpc::ServerReaderWriter<pb::BackgroundSummary, grpc::ByteBuffer>* stream) {
  VOXCAP_AUTHORIZE(c);
  StatusOr<std::unique_ptr<StreamSlot>> slot = OpenStream(c, true);
  if (!slot.ok()) return ToGrpc(slot.status());
  // Each frame set is checked and decoded as it arrives (a bad one ends the
  // upload at once, its bytes are never held with the others); only the
  // decoded images stay, charged to the memory budget.
  pb::FrameSet fs;
  int64_t session = 0;
  std::shared_ptr<LiveSession> live;
  std::optional<LiveSession::BackgroundUpload> upload;
  FrameSetReader reader(stream);
  while (reader.Next(&fs)) {
    (*slot)->Touch();
    if (session == 0) {
      session = fs.session_id();
      if (session == 0) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                            "background: the first frame set must carry session_id");
      }
      StatusOr<std::shared_ptr<LiveSession>> l = sessions_->Live(session);
      if (!l.ok()) return ToGrpc(l.status());
      live = std::move(*l);
      upload.emplace(live->StartBackground());
    }
    if (fs.session_id() != 0 && fs.session_id() != session) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          "background: frame sets of one upload must belong to one session");
    }
    if (Status s = upload->Add(fs); !s.ok()) return ToGrpc(s);
    fs.Clear();
  }
  if (c->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "background: upload cancelled");
  if (!reader.error().ok()) return reader.error();
  if (!upload || upload->frames() == 0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "background: no frame sets");
  }
  const int frames = upload->frames();
  if (Status s = live->SetBackground(std::move(*upload)); !s.ok()) return ToGrpc(s);
  pb::BackgroundSummary out;
  out.set_session_id(session);
  out.set_frames(frames);
  if (!stream->Write(out)) return grpc::Status(grpc::StatusCode::CANCELLED, "background: the client went away");
  return grpc::Status::OK;
}

grpc::Status CaptureService::ListTracks(grpc::ServerContext* c, const pb::ListTracksRequest* r,
                                        pb::ListTracksResponse* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Tracks(*r); });
}

grpc::Status CaptureService::GetPoses(grpc::ServerContext* c, const pb::GetPosesRequest* r,
                                      pb::GetPosesResponse* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Poses(*r); });
}

grpc::Status CaptureService::GetPresence(grpc::ServerContext* c, const pb::GetPresenceRequest* r,
                                         pb::GetPresenceResponse* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Presence(*r); });
}

grpc::Status CaptureService::ListEvents(grpc::ServerContext* c, const pb::ListEventsRequest* r,
                                        pb::ListEventsResponse* out) {
  VOXCAP_AUTHORIZE(c);
  return Reply(out, [&] { return sessions_->Events(*r); });
}

// The API's enum by its name (EXPORT_CSV -> "csv"): one list of formats, the storage's.
StatusOr<ExportFormat> ToExportFormat(pb::ExportFormat f) {
  const std::string& name = pb::ExportFormat_Name(f);
  std::string lower;
  if (f != pb::EXPORT_FORMAT_UNSPECIFIED && name.rfind("EXPORT_", 0) == 0) {
    for (char ch : name.substr(7)) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  }
  StatusOr<ExportFormat> format = ParseExportFormat(lower);
  if (!format.ok()) return format.status().WithPrefix("export");
  return format;
}

grpc::Status CaptureService::Export(grpc::ServerContext* c, const pb::ExportRequest* r,
                                    grpc::ServerWriter<pb::ExportChunk>* writer) {
  VOXCAP_AUTHORIZE(c);
  StatusOr<std::unique_ptr<StreamSlot>> slot = OpenStream(c, false);
  if (!slot.ok()) return ToGrpc(slot.status());
  StatusOr<ExportFormat> format = ToExportFormat(r->format());
  if (!format.ok()) return ToGrpc(format.status());
  StatusOr<ExportInfo> info = DescribeExport(r->session_id(), r->track(), *format);
  if (!info.ok()) return ToGrpc(info.status());
  bool first = true;
  Status s = WriteExport(*sessions_->store(), r->session_id(), r->track(), *format,
                         [&](const std::string& chunk) {
                           pb::ExportChunk ch;
                           ch.set_data(chunk);
                           if (first) {
                             ch.set_content_type(info->content_type);
                             ch.set_filename(info->filename);
                             first = false;
                           }
                           return !c->IsCancelled() && writer->Write(ch);
                         });
  return ToGrpc(s);
}

}  // namespace voxcap
