#include "client/client.h"

#include <deque>
#include <mutex>
#include <thread>

#include "core/text.h"

namespace voxcap {

namespace {
using Clock = std::chrono::steady_clock;
}

Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

void PackMask(const cv::Mat& mask8, pb::Mask* out) {
  const int w = mask8.cols, h = mask8.rows;
  const size_t row_bytes = (static_cast<size_t>(w) + 7) / 8;
  std::string bits(row_bytes * h, '\0');
  for (int y = 0; y < h; ++y) {
    const uint8_t* src = mask8.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (src[x]) bits[row_bytes * y + (x >> 3)] |= static_cast<char>(1 << (x & 7));
    }
  }
  out->set_width(w);
  out->set_height(h);
  out->set_bits(std::move(bits));
}

Status ClientOptions::Check() const {
  if (server.empty() || server.rfind(':') == std::string::npos) {
    return InvalidArgumentError("server \"" + Printable(server) + "\" is not host:port");
  }
  if (max_message_bytes < 1024) {
    return InvalidArgumentError("max_message_bytes is " + std::to_string(max_message_bytes) + " (at least 1024)");
  }
  if (connect_timeout_ms < 1) {
    return InvalidArgumentError("connect_timeout_ms is " + std::to_string(connect_timeout_ms) + " (at least 1)");
  }
  // Sent in a header: no line breaks or control bytes.
  for (unsigned char ch : token) {
    if (ch < 0x20 || ch == 0x7f) return InvalidArgumentError("token: control characters are not allowed");
  }
  return OkStatus();
}

StatusOr<std::unique_ptr<VoxcapClient>> VoxcapClient::Connect(const ClientOptions& o) {
  VOXCAP_RETURN_IF_ERROR(o.Check());
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(o.max_message_bytes);
  args.SetMaxSendMessageSize(o.max_message_bytes);
  std::unique_ptr<VoxcapClient> c(new VoxcapClient());
  c->options_ = o;
  c->channel_ = grpc::CreateCustomChannel(o.server, grpc::InsecureChannelCredentials(), args);
  if (!c->channel_->WaitForConnected(std::chrono::system_clock::now() +
                                     std::chrono::milliseconds(o.connect_timeout_ms))) {
    return UnavailableError("no voxcap server answers at " + o.server + " (within " +
                            std::to_string(o.connect_timeout_ms) + " ms)");
  }
  c->stub_ = pb::Capture::NewStub(c->channel_);
  return c;
}

std::unique_ptr<grpc::ClientContext> VoxcapClient::Context() const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  if (!options_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + options_.token);
  return ctx;
}

// One unary call of the stub, with the token; the server's status as ours.
template <typename Req, typename Resp>
StatusOr<Resp> Call(const VoxcapClient& c, pb::Capture::Stub* stub,
                    grpc::Status (pb::Capture::Stub::*method)(grpc::ClientContext*, const Req&, Resp*),
                    const Req& req) {
  auto ctx = c.Context();
  Resp resp;
  if (grpc::Status s = (stub->*method)(ctx.get(), req, &resp); !s.ok()) return FromGrpc(s);
  return resp;
}

// A request that names only its session.
template <typename Req>
Req ForSession(int64_t id) {
  Req r;
  r.set_session_id(id);
  return r;
}

// The elements of a response's repeated field (`field` is its accessor).
template <typename Resp, typename T>
StatusOr<std::vector<T>> Elements(StatusOr<Resp> resp,
                                  const google::protobuf::RepeatedPtrField<T>& (Resp::*field)() const) {
  if (!resp.ok()) return resp.status();
  const google::protobuf::RepeatedPtrField<T>& all = ((*resp).*field)();
  return std::vector<T>(all.begin(), all.end());
}

using Stub = pb::Capture::Stub;

StatusOr<pb::Session> VoxcapClient::CreateSession(const pb::CreateSessionRequest& r) {
  return Call(*this, stub_.get(), &Stub::CreateSession, r);
}

StatusOr<pb::Session> VoxcapClient::GetSession(int64_t id) {
  return Call(*this, stub_.get(), &Stub::GetSession, ForSession<pb::GetSessionRequest>(id));
}

StatusOr<std::vector<pb::Session>> VoxcapClient::ListSessions() {
  return Elements(Call(*this, stub_.get(), &Stub::ListSessions, pb::ListSessionsRequest()),
                  &pb::ListSessionsResponse::sessions);
}

StatusOr<pb::Session> VoxcapClient::CloseSession(int64_t id) {
  return Call(*this, stub_.get(), &Stub::CloseSession, ForSession<pb::CloseSessionRequest>(id));
}

StatusOr<pb::Session> VoxcapClient::ResumeSession(int64_t id) {
  return Call(*this, stub_.get(), &Stub::ResumeSession, ForSession<pb::ResumeSessionRequest>(id));
}

StatusOr<pb::BackgroundSummary> VoxcapClient::UploadBackground(int64_t session,
                                                              const std::vector<pb::FrameSet>& frames) {
  auto ctx = Context();
  pb::BackgroundSummary summary;
  auto writer = stub_->UploadBackground(ctx.get(), &summary);
  for (size_t i = 0; i < frames.size(); ++i) {
    pb::FrameSet fs = frames[i];
    if (i == 0) fs.set_session_id(session);
    if (!writer->Write(fs)) break;  // the server ended the call; Finish says why
  }
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  if (!s.ok()) return FromGrpc(s);
  return summary;
}

StatusOr<StreamStats> VoxcapClient::Stream(int64_t session, const NextFrame& next,
                                           const OnResult& on_result, const StreamOptions& o) {
  auto ctx = Context();
  auto stream = stub_->StreamFrames(ctx.get());
  std::mutex mu;
  std::deque<std::pair<int64_t, Clock::time_point>> sent;  // frame, send time, in order
  StreamStats stats;
  const Clock::time_point start = Clock::now();
  std::thread sender([&] {
    pb::FrameSet fs;
    bool first = true;
    int64_t ts0 = 0;
    while (next(&fs)) {
      if (first) {
        fs.set_session_id(session);
        ts0 = fs.timestamp_us();
      }
      if (o.capture_pace) {
        std::this_thread::sleep_until(start + std::chrono::microseconds(fs.timestamp_us() - ts0));
      }
      {
        std::lock_guard<std::mutex> l(mu);
        sent.emplace_back(fs.frame(), Clock::now());
        ++stats.sent;
      }
      if (!stream->Write(fs)) break;  // the server ended the stream
      first = false;
      fs.Clear();
    }
    stream->WritesDone();
  });
  pb::FrameResult r;
  Clock::time_point last = start;
  while (stream->Read(&r)) {
    const Clock::time_point now = Clock::now();
    last = now;
    double latency = 0;
    {
      std::lock_guard<std::mutex> l(mu);
      // Results come in order; frame sets without one were dropped.
      while (!sent.empty() && sent.front().first != r.frame()) sent.pop_front();
      if (!sent.empty()) {
        latency = std::chrono::duration<double, std::milli>(now - sent.front().second).count();
        sent.pop_front();
      }
    }
    ++stats.results;
    if (r.has_error()) ++stats.errors;
    stats.dropped = r.dropped_frames();
    stats.latency_ms.push_back(latency);
    if (on_result) on_result(r, latency);
  }
  sender.join();
  stats.seconds = std::chrono::duration<double>(last - start).count();
  grpc::Status s = stream->Finish();
  if (!s.ok()) return FromGrpc(s);
  return stats;
}

StatusOr<std::vector<pb::Track>> VoxcapClient::Tracks(int64_t session) {
  return Elements(Call(*this, stub_.get(), &Stub::ListTracks, ForSession<pb::ListTracksRequest>(session)),
                  &pb::ListTracksResponse::tracks);
}

StatusOr<std::vector<pb::StoredPose>> VoxcapClient::Poses(int64_t session, int track, int64_t from_us,
                                                          int64_t to_us, int page_size) {
  std::vector<pb::StoredPose> all;
  pb::GetPosesRequest r = ForSession<pb::GetPosesRequest>(session);
  r.set_track(track);
  r.set_from_us(from_us);
  r.set_to_us(to_us);
  r.set_page_size(page_size);
  while (true) {
    VOXCAP_ASSIGN_OR_RETURN(pb::GetPosesResponse resp, Call(*this, stub_.get(), &Stub::GetPoses, r));
    for (pb::StoredPose& p : *resp.mutable_poses()) all.push_back(std::move(p));
    if (resp.next_page_token().empty()) return all;
    r.set_page_token(resp.next_page_token());
  }
}

StatusOr<std::vector<pb::Presence>> VoxcapClient::Presence(int64_t session, int track, int max_gap_frames) {
  pb::GetPresenceRequest r = ForSession<pb::GetPresenceRequest>(session);
  r.set_track(track);
  r.set_max_gap_frames(max_gap_frames);
  return Elements(Call(*this, stub_.get(), &Stub::GetPresence, r), &pb::GetPresenceResponse::intervals);
}

StatusOr<std::vector<pb::Event>> VoxcapClient::Events(int64_t session, int64_t from_us, int64_t to_us) {
  pb::ListEventsRequest r = ForSession<pb::ListEventsRequest>(session);
  r.set_from_us(from_us);
  r.set_to_us(to_us);
  return Elements(Call(*this, stub_.get(), &Stub::ListEvents, r), &pb::ListEventsResponse::events);
}

StatusOr<std::string> VoxcapClient::Export(int64_t session, int track, pb::ExportFormat format,
                                           std::ostream& out) {
  pb::ExportRequest r;
  r.set_session_id(session);
  r.set_track(track);
  r.set_format(format);
  auto ctx = Context();
  auto reader = stub_->Export(ctx.get(), r);
  pb::ExportChunk chunk;
  std::string filename;
  while (reader->Read(&chunk)) {
    if (!chunk.filename().empty()) filename = chunk.filename();
    out.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return FromGrpc(s);
  if (!out) return UnavailableError("export: writing the output failed");
  return filename;
}

}  // namespace voxcap
