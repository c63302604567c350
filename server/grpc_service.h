// The gRPC front end: voxcap.v1.Capture over the session manager.
#pragma once

#include <string>

#include <grpcpp/grpcpp.h>

#include "proto/voxcap.grpc.pb.h"
#include "server/session_manager.h"

namespace voxcap {

grpc::Status ToGrpc(const Status& s);

// Constant-time comparison of a presented token with the expected one.
bool TokenMatches(const std::string& presented, const std::string& expected);

class CaptureService final : public pb::Capture::Service {
 public:
  // `token` empty = no token required.
  CaptureService(SessionManager* sessions, std::string token)
      : sessions_(sessions), token_(std::move(token)) {}

  grpc::Status CreateSession(grpc::ServerContext* c, const pb::CreateSessionRequest* r,
                             pb::Session* out) override;
  grpc::Status GetSession(grpc::ServerContext* c, const pb::GetSessionRequest* r,
                          pb::Session* out) override;
  grpc::Status ListSessions(grpc::ServerContext* c, const pb::ListSessionsRequest* r,
                            pb::ListSessionsResponse* out) override;
  grpc::Status CloseSession(grpc::ServerContext* c, const pb::CloseSessionRequest* r,
                            pb::Session* out) override;
  grpc::Status UploadBackground(grpc::ServerContext* c, grpc::ServerReader<pb::FrameSet>* reader,
                                pb::BackgroundSummary* out) override;
  grpc::Status StreamFrames(grpc::ServerContext* c,
                            grpc::ServerReaderWriter<pb::FrameResult, pb::FrameSet>* stream) override;
  grpc::Status Subscribe(grpc::ServerContext* c, const pb::SubscribeRequest* r,
                         grpc::ServerWriter<pb::FrameResult>* writer) override;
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
  grpc::Status Authorize(grpc::ServerContext* c) const;

  SessionManager* sessions_;
  std::string token_;
};

}  // namespace voxcap
