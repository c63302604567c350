// The gRPC front end: voxcap.v1.Capture over the session manager.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <list>
#include <mutex>
#include <string>
#include <thread>

#include <boost/asio/thread_pool.hpp>
#include <grpcpp/grpcpp.h>

#include "proto/voxcap.grpc.pb.h"
#include "server/session_manager.h"

namespace voxcap {

grpc::Status ToGrpc(const Status& s);

// Constant-time comparison of a presented token with the expected one.
bool TokenMatches(const std::string& presented, const std::string& expected);

struct StreamLimits {
  // Long-lived calls (StreamFrames, UploadBackground, Subscribe, Export) at
  // once, over all clients. Each holds a thread of the sync server, so this
  // stays below the server's thread cap: unary calls and health checks
  // always find a thread.
  int max_streams = 128;
  // A StreamFrames or UploadBackground that receives nothing for this long
  // is cancelled (a client at capture pace sends every 33 ms).
  int idle_timeout_ms = 60000;
  Status Check() const;
};

// StreamFrames and Subscribe are on gRPC's callback API (no thread per
// stream: a frame stream reads its next frame set only when the session's
// queue has room, and writes results as the session stores them; a live
// subscription is woken by the session). The other methods are synchronous
// (short calls; UploadBackground and Export end on their own).
using CaptureServiceBase =
    pb::Capture::WithCallbackMethod_Subscribe<pb::Capture::WithRawCallbackMethod_StreamFrames<pb::Capture::Service>>;

class CaptureService final : public CaptureServiceBase {
 public:
  // `token` empty = no token required.
  CaptureService(SessionManager* sessions, std::string token, StreamLimits limits = {});
  ~CaptureService() override;

  grpc::Status CreateSession(grpc::ServerContext* c, const pb::CreateSessionRequest* r,
                             pb::Session* out) override;
  grpc::Status GetSession(grpc::ServerContext* c, const pb::GetSessionRequest* r,
                          pb::Session* out) override;
  grpc::Status ListSessions(grpc::ServerContext* c, const pb::ListSessionsRequest* r,
                            pb::ListSessionsResponse* out) override;
  grpc::Status CloseSession(grpc::ServerContext* c, const pb::CloseSessionRequest* r,
                            pb::Session* out) override;
  grpc::Status ResumeSession(grpc::ServerContext* c, const pb::ResumeSessionRequest* r,
                             pb::Session* out) override;
  // UploadBackground and StreamFrames read each message as bytes and parse
  // it here (the constructor installs UploadBackground's in place of the
  // generated handler; StreamFrames is a raw callback method): a reader
  // reports a message that cannot be parsed exactly as it reports the end of
  // the stream, so a broken message would end an upload or a stream with OK.
  // Here it is INVALID_ARGUMENT.
  grpc::Status UploadBackgroundBytes(grpc::ServerContext* c,
                                     grpc::ServerReaderWriter<pb::BackgroundSummary, grpc::ByteBuffer>* stream);
  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StreamFrames(grpc::CallbackServerContext* c) override;
  grpc::ServerWriteReactor<pb::FrameResult>* Subscribe(grpc::CallbackServerContext* c,
                                                        const pb::SubscribeRequest* r) override;
  grpc::Status ListTracks(grpc::ServerContext* c, const pb::ListTracksRequest* r,
                          pb::ListTracksResponse* out) override;
  grpc::Status GetPoses(grpc::ServerContext* c, const pb::GetPosesRequest* r,
                        pb::GetPosesResponse* out) override;
  grpc::Status GetPresence(grpc::ServerContext* c, const pb::GetPresenceRequest* r,
                           pb::GetPresenceResponse* out) override;
  grpc::Status ListEvents(grpc::ServerContext* c, const pb::ListEventsRequest* r,
                          pb::ListEventsResponse* out) override;
  grpc::Status Export(grpc::ServerContext* c, const pb::ExportRequest* r,
                      grpc::ServerWriter<pb::ExportChunk>* writer) override;

 private:
  // UNAUTHENTICATED unless the call carries "authorization: Bearer <token>".
  grpc::Status Authorize(grpc::ServerContextBase* c) const;

  // A slot for one long-lived call, or RESOURCE_EXHAUSTED at the cap. With
  // `idle_reaped`, the call is cancelled once it has not called Touch() for
  // idle_timeout_ms.
  class StreamSlot;
  StatusOr<std::unique_ptr<StreamSlot>> OpenStream(grpc::ServerContextBase* c, bool idle_reaped);
  void ReapIdle();
  // Runs `f` on the service's own small pool (never on a session's thread).
  void Post(std::function<void()> f);

  class FrameStream;   // the StreamFrames reactor (grpc_streams.cc)
  class LiveWriter;    // the Subscribe reactor (grpc_streams.cc)

  SessionManager* sessions_;
  std::string token_;
  StreamLimits limits_;
  struct Open {
    grpc::ServerContextBase* context;
    bool idle_reaped;
    std::shared_ptr<std::atomic<int64_t>> last_active_ns;
  };
  std::mutex streams_mu_;
  std::condition_variable streams_cv_;
  std::list<Open> streams_;
  bool stopping_ = false;
  std::thread reaper_;
  std::unique_ptr<boost::asio::thread_pool> pool_;
};

inline int64_t SteadyNowNs() { return std::chrono::steady_clock::now().time_since_epoch().count(); }

class CaptureService::StreamSlot {
 public:
  StreamSlot(CaptureService* owner, std::list<Open>::iterator it) : owner_(owner), it_(it) {}
  ~StreamSlot() {
    std::lock_guard<std::mutex> l(owner_->streams_mu_);
    owner_->streams_.erase(it_);
  }
  void Touch() { it_->last_active_ns->store(SteadyNowNs(), std::memory_order_relaxed); }

 private:
  CaptureService* owner_;
  std::list<Open>::iterator it_;
};

}  // namespace voxcap
