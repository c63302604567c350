// The C++ client of voxcap's gRPC API, used by the `voxcap` command line,
// the tests and the benchmark.
//
//   auto c = VoxcapClient::Connect({.server = "127.0.0.1:50051"});
//   pb::Session s = *(*c)->CreateSession(request);
//   (*c)->UploadBackground(s.id(), background_frame_sets);
//   (*c)->Stream(s.id(), next_frame_set, on_result, {});
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <opencv2/core.hpp>

#include "core/status.h"
#include "proto/voxcap.grpc.pb.h"

namespace voxcap {

namespace pb = ::voxcap::v1;

struct ClientOptions {
  std::string server = "127.0.0.1:50051";
  std::string token;                  // sent as "authorization: Bearer <token>"
  int max_message_bytes = 64 << 20;
  int connect_timeout_ms = 5000;
  // INVALID_ARGUMENT naming the first field out of range (Connect checks).
  Status Check() const;
};

struct StreamOptions {
  // Send each frame set at its capture time (relative to the first), as a
  // live camera rig would; false = as fast as the server takes them.
  bool capture_pace = false;
};

struct StreamStats {
  int64_t sent = 0, results = 0, errors = 0, dropped = 0;
  double seconds = 0;               // first send to last result
  std::vector<double> latency_ms;   // per result: send of the frame set to its result
  double Fps() const { return seconds > 0 ? results / seconds : 0; }
};

// Status from a gRPC status (same codes).
Status FromGrpc(const grpc::Status& s);

// A client-side foreground mask (any non-zero pixel of an 8-bit image is
// foreground) in the API's packed form: for clients that segment their
// views themselves, so the server skips segmentation.
void PackMask(const cv::Mat& mask8, pb::Mask* out);

class VoxcapClient {
 public:
  // Waits until the server answers (or the timeout passes: UNAVAILABLE).
  static StatusOr<std::unique_ptr<VoxcapClient>> Connect(const ClientOptions& options);

  StatusOr<pb::Session> CreateSession(const pb::CreateSessionRequest& r);
  StatusOr<pb::Session> GetSession(int64_t id);
  StatusOr<std::vector<pb::Session>> ListSessions();
  StatusOr<pb::Session> CloseSession(int64_t id);
  StatusOr<pb::Session> ResumeSession(int64_t id);
  StatusOr<pb::BackgroundSummary> UploadBackground(int64_t session, const std::vector<pb::FrameSet>& frames);

  // Streams frame sets: `next` fills the next one and returns false at the
  // end (called from a sending thread); `on_result` sees every result with
  // its latency (called on this thread, in order). Ends when every result
  // is in. The stream's final status is the return value's.
  using NextFrame = std::function<bool(pb::FrameSet*)>;
  using OnResult = std::function<void(const pb::FrameResult&, double latency_ms)>;
  StatusOr<StreamStats> Stream(int64_t session, const NextFrame& next, const OnResult& on_result,
                               const StreamOptions& options);

  StatusOr<std::vector<pb::Track>> Tracks(int64_t session);
  // Every pose of a track in [from_us, to_us] (0 = open), following the pages.
  StatusOr<std::vector<pb::StoredPose>> Poses(int64_t session, int track, int64_t from_us = 0,
                                              int64_t to_us = 0, int page_size = 0);
  StatusOr<std::vector<pb::Presence>> Presence(int64_t session, int track, int max_gap_frames);
  StatusOr<std::vector<pb::Event>> Events(int64_t session, int64_t from_us = 0, int64_t to_us = 0);
  // Writes the export to `out`; returns the server's suggested file name.
  StatusOr<std::string> Export(int64_t session, int track, pb::ExportFormat format, std::ostream& out);

  pb::Capture::Stub& stub() { return *stub_; }
  // A context carrying the token.
  std::unique_ptr<grpc::ClientContext> Context() const;

 private:
  VoxcapClient() = default;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Capture::Stub> stub_;
};

}  // namespace voxcap
