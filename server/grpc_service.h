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
  // once, over all clients. None holds a thread; each holds its buffers.
  int max_streams = 128;
  // A StreamFrames or UploadBackground that receives nothing for this long
  // is cancelled (a client at capture pace sends every 33 ms).
  int idle_timeout_ms = 60000;
  // Threads that run the calls' blocking work: storage reads and writes, a
  // session's creation, close and resume, decoding a background frame set,
  // producing an export chunk. Calls beyond wait their turn in a queue.
  int workers = 16;
  Status Check() const;
};

// Every method is on gRPC's callback API: no call holds a thread while it
// waits. A frame stream reads its next frame set only when the session's
// queue has room and writes results as the session stores them; a live
// subscription is woken by the session; unary calls, uploads and exports
// hand their blocking work to the service's worker pool, so gRPC's own
// threads never wait on SQLite or a session.
class CaptureService final : public pb::Capture::Service {
 public:
  // `token` empty = no token required.
  CaptureService(SessionManager* sessions, std::string token, StreamLimits limits = {});
  ~CaptureService() override;

 private:
  // UNAUTHENTICATED unless the call carries "authorization: Bearer <token>".
  grpc::Status Authorize(grpc::ServerContextBase* c) const;

  // A slot for one long-lived call, or RESOURCE_EXHAUSTED at the cap. With
  // `idle_reaped`, the call is cancelled once it has not called Touch() for
  // idle_timeout_ms.
  class StreamSlot;
  StatusOr<std::unique_ptr<StreamSlot>> OpenStream(grpc::ServerContextBase* c, bool idle_reaped);
  // Authorize, then OpenStream: what every long call does first.
  grpc::Status OpenCall(grpc::ServerContextBase* c, bool idle_reaped, std::unique_ptr<StreamSlot>* slot);
  // The frame sets a StreamFrames or UploadBackground call reads: each
  // parsed from its bytes, all of the session the first one names.
  class StreamInput;
  void ReapIdle();
  // Runs `f` on the worker pool (blocking work; never on gRPC's threads).
  void Work(std::function<void()> f);
  // Runs `f` on a 2-thread pool of quick hand-offs (a frame stream's retry
  // once its session has room), which blocking work never delays.
  void Post(std::function<void()> f);
  // Installs `f(request)` -> StatusOr<Response> as the unary method `name`,
  // run on the worker pool once the call is authorized.
  template <typename Request, typename Response, typename F>
  void Unary(const char* name, F f);
  int MethodIndex(const char* name) const;

  // The reactors (grpc_streams.cc, grpc_calls.cc). StreamFrames and
  // UploadBackground read each message as bytes and parse it themselves: a
  // reader reports a message that cannot be parsed exactly as it reports
  // the end of the stream, so a broken message would end an upload or a
  // stream with OK. Here it is INVALID_ARGUMENT.
  class FrameStream;       // StreamFrames
  class LiveWriter;        // Subscribe
  class BackgroundReader;  // UploadBackground
  class ExportWriter;      // Export
  using BytesBidi = grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>;
  BytesBidi* NewFrameStream(grpc::CallbackServerContext* c);
  grpc::ServerWriteReactor<pb::FrameResult>* NewLiveWriter(grpc::CallbackServerContext* c,
                                                           const pb::SubscribeRequest* r);
  grpc::ServerReadReactor<grpc::ByteBuffer>* NewBackgroundReader(grpc::CallbackServerContext* c,
                                                                 grpc::ByteBuffer* reply);
  grpc::ServerWriteReactor<pb::ExportChunk>* NewExportWriter(grpc::CallbackServerContext* c,
                                                             const pb::ExportRequest* r);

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
  std::unique_ptr<boost::asio::thread_pool> pool_, workers_;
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

// (see CaptureService::StreamInput)
class CaptureService::StreamInput {
 public:
  explicit StreamInput(std::string what) : what_(std::move(what)) {}
  // Parses the next message into frames(); on the first, finds its session.
  // INVALID_ARGUMENT for a message that is not a FrameSet (naming its
  // position), a first one with no session or a later one of another
  // session; the session lookup's error otherwise.
  grpc::Status Next(grpc::ByteBuffer* bytes, SessionManager* sessions);
  pb::FrameSet& frames() { return frames_; }
  const std::shared_ptr<LiveSession>& live() const { return live_; }
  int64_t session() const { return session_; }
  int64_t count() const { return count_; }

 private:
  std::string what_;  // "stream" or "upload", in messages
  pb::FrameSet frames_;
  std::shared_ptr<LiveSession> live_;
  int64_t session_ = 0, count_ = 0;
};

}  // namespace voxcap
