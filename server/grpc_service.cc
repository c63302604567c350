#include "server/grpc_service.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <optional>
#include <thread>

#include <boost/asio/post.hpp>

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
  if (workers < 1 || workers > 1024) {
    return InvalidArgumentError("--grpc-threads is " + std::to_string(workers) + " (1 to 1024)");
  }
  return OkStatus();
}

int CaptureService::MethodIndex(const char* name) const {
  // The generated service adds its methods in the proto's order, so a
  // method's index is its index in the service descriptor.
  static const google::protobuf::ServiceDescriptor* service =
      pb::FrameSet::descriptor()->file()->FindServiceByName("Capture");
  return service->FindMethodByName(name)->index();
}

template <typename Request, typename Response, typename F>
void CaptureService::Unary(const char* name, F f) {
  MarkMethodCallback(
      MethodIndex(name),
      new grpc::internal::CallbackUnaryHandler<Request, Response>(
          [this, f](grpc::CallbackServerContext* c, const Request* request, Response* response) {
            grpc::ServerUnaryReactor* reactor = c->DefaultReactor();
            if (grpc::Status auth = Authorize(c); !auth.ok()) {
              reactor->Finish(auth);
              return reactor;
            }
            // The request and response live until Finish.
            Work([f, reactor, request, response] {
              StatusOr<Response> r = f(*request);
              if (r.ok()) *response = std::move(*r);
              reactor->Finish(r.ok() ? grpc::Status::OK : ToGrpc(r.status()));
            });
            return reactor;
          }));
}

CaptureService::CaptureService(SessionManager* sessions, std::string token, StreamLimits limits)
    : sessions_(sessions), token_(std::move(token)), limits_(limits) {
  pool_ = std::make_unique<boost::asio::thread_pool>(2);
  workers_ = std::make_unique<boost::asio::thread_pool>(static_cast<size_t>(std::max(1, limits_.workers)));
  SessionManager* m = sessions_;
  using namespace pb;  // NOLINT(google-build-using-namespace): the method table reads better
  Unary<CreateSessionRequest, Session>("CreateSession", [m](const auto& r) { return m->Create(r); });
  Unary<GetSessionRequest, Session>("GetSession", [m](const auto& r) { return m->Get(r.session_id()); });
  Unary<ListSessionsRequest, ListSessionsResponse>("ListSessions", [m](const auto&) { return m->List(); });
  Unary<CloseSessionRequest, Session>("CloseSession", [m](const auto& r) { return m->Close(r.session_id()); });
  Unary<ResumeSessionRequest, Session>("ResumeSession", [m](const auto& r) { return m->Resume(r.session_id()); });
  Unary<ListTracksRequest, ListTracksResponse>("ListTracks", [m](const auto& r) { return m->Tracks(r); });
  Unary<GetPosesRequest, GetPosesResponse>("GetPoses", [m](const auto& r) { return m->Poses(r); });
  Unary<GetPresenceRequest, GetPresenceResponse>("GetPresence", [m](const auto& r) { return m->Presence(r); });
  Unary<ListEventsRequest, ListEventsResponse>("ListEvents", [m](const auto& r) { return m->Events(r); });
  using grpc::ByteBuffer;
  MarkMethodRawCallback(MethodIndex("UploadBackground"),
                        new grpc::internal::CallbackClientStreamingHandler<ByteBuffer, ByteBuffer>(
                            [this](grpc::CallbackServerContext* c, ByteBuffer* reply) {
                              return NewBackgroundReader(c, reply);
                            }));
  MarkMethodRawCallback(MethodIndex("StreamFrames"),
                        new grpc::internal::CallbackBidiHandler<ByteBuffer, ByteBuffer>(
                            [this](grpc::CallbackServerContext* c) { return NewFrameStream(c); }));
  MarkMethodCallback(MethodIndex("Subscribe"),
                     new grpc::internal::CallbackServerStreamingHandler<SubscribeRequest, FrameResult>(
                         [this](grpc::CallbackServerContext* c, const SubscribeRequest* r) {
                           return NewLiveWriter(c, r);
                         }));
  MarkMethodCallback(MethodIndex("Export"),
                     new grpc::internal::CallbackServerStreamingHandler<ExportRequest, ExportChunk>(
                         [this](grpc::CallbackServerContext* c, const ExportRequest* r) {
                           return NewExportWriter(c, r);
                         }));
  reaper_ = std::thread([this] { ReapIdle(); });
}

void CaptureService::Post(std::function<void()> f) { boost::asio::post(*pool_, std::move(f)); }
void CaptureService::Work(std::function<void()> f) { boost::asio::post(*workers_, std::move(f)); }

CaptureService::~CaptureService() {
  {
    std::lock_guard<std::mutex> l(streams_mu_);
    stopping_ = true;
  }
  streams_cv_.notify_all();
  reaper_.join();
  workers_->join();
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

grpc::Status CaptureService::OpenCall(grpc::ServerContextBase* c, bool idle_reaped,
                                      std::unique_ptr<StreamSlot>* slot) {
  if (grpc::Status auth = Authorize(c); !auth.ok()) return auth;
  StatusOr<std::unique_ptr<StreamSlot>> s = OpenStream(c, idle_reaped);
  if (!s.ok()) return ToGrpc(s.status());
  *slot = std::move(*s);
  return grpc::Status::OK;
}

grpc::Status CaptureService::StreamInput::Next(grpc::ByteBuffer* bytes, SessionManager* sessions) {
  const auto invalid = [](const std::string& m) { return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, m); };
  ++count_;
  frames_.Clear();
  if (!grpc::SerializationTraits<pb::FrameSet>::Deserialize(bytes, &frames_).ok()) {
    return invalid("message " + std::to_string(count_) + " of the " + what_ +
                   " is not a FrameSet (it cannot be parsed); the " + what_ + " ends there");
  }
  if (!live_) {
    session_ = frames_.session_id();
    if (session_ == 0) return invalid("the first frame set of a " + what_ + " must carry session_id");
    StatusOr<std::shared_ptr<LiveSession>> live = sessions->Live(session_);
    if (!live.ok()) return ToGrpc(live.status());
    live_ = std::move(*live);
  } else if (frames_.session_id() != 0 && frames_.session_id() != session_) {
    return invalid("frame sets of one " + what_ + " must belong to one session (" + std::to_string(session_) +
                   ", then " + std::to_string(frames_.session_id()) + ")");
  }
  return grpc::Status::OK;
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

}  // namespace voxcap
