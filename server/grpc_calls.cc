// UploadBackground and Export on gRPC's callback API. Both are a sequence of
// blocking steps (decoding a frame set, storing the model; reading a page of
// poses) with network operations between them: each step runs on the
// service's worker pool and starts the next read or write when it is done,
// so no thread waits on the client.
//
// Lifetime: exactly one thing is outstanding at a time (a worker step, a
// read or a write), and Finish is called only at the end of one of them,
// so gRPC's OnDone (which deletes the reactor) never runs while a step does.
#include <atomic>
#include <memory>
#include <optional>
#include <string>

#include "server/grpc_service.h"
#include "server/log.h"
#include "storage/export.h"

namespace voxcap {

namespace {

grpc::Status Invalid(const std::string& m) { return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, m); }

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

}  // namespace

class CaptureService::BackgroundReader : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  BackgroundReader(CaptureService* service, grpc::CallbackServerContext* context, grpc::ByteBuffer* reply)
      : service_(service), reply_(reply) {
    if (grpc::Status auth = service_->Authorize(context); !auth.ok()) {
      Finish(auth);
      return;
    }
    StatusOr<std::unique_ptr<StreamSlot>> slot = service_->OpenStream(context, true);
    if (!slot.ok()) {
      Finish(ToGrpc(slot.status()));
      return;
    }
    slot_ = std::move(*slot);
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (ok) slot_->Touch();
    service_->Work([this, ok] { ok ? Add() : End(); });
  }
  void OnCancel() override { cancelled_.store(true); }
  void OnDone() override { delete this; }

 private:
  // On a worker: one frame set checked and decoded (a bad one ends the
  // upload at once; its bytes are never held with the others; only the
  // decoded images stay, charged to the memory budget).
  void Add() {
    ++count_;
    frames_.Clear();
    if (!grpc::SerializationTraits<pb::FrameSet>::Deserialize(&in_, &frames_).ok()) {
      return Finish(Invalid("message " + std::to_string(count_) +
                            " of the stream is not a FrameSet (it cannot be parsed); the stream ends there"));
    }
    if (!live_) {
      session_ = frames_.session_id();
      if (session_ == 0) return Finish(Invalid("background: the first frame set must carry session_id"));
      StatusOr<std::shared_ptr<LiveSession>> live = service_->sessions_->Live(session_);
      if (!live.ok()) return Finish(ToGrpc(live.status()));
      live_ = std::move(*live);
      upload_.emplace(live_->StartBackground());
    } else if (frames_.session_id() != 0 && frames_.session_id() != session_) {
      return Finish(Invalid("background: frame sets of one upload must belong to one session"));
    }
    if (Status s = upload_->Add(frames_); !s.ok()) return Finish(ToGrpc(s));
    in_.Clear();
    StartRead(&in_);
  }

  // On a worker: the client is done sending (or gone); the model is built
  // and stored, then the summary sent.
  void End() {
    if (cancelled_.load()) {
      return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "background: upload cancelled"));
    }
    if (!upload_ || upload_->frames() == 0) return Finish(Invalid("background: no frame sets"));
    const int frames = upload_->frames();
    if (Status s = live_->SetBackground(std::move(*upload_)); !s.ok()) return Finish(ToGrpc(s));
    pb::BackgroundSummary out;
    out.set_session_id(session_);
    out.set_frames(frames);
    bool own = false;
    Finish(grpc::SerializationTraits<pb::BackgroundSummary>::Serialize(out, reply_, &own));
  }

  CaptureService* service_;
  grpc::ByteBuffer* reply_;
  std::unique_ptr<StreamSlot> slot_;
  grpc::ByteBuffer in_;
  pb::FrameSet frames_;
  int64_t session_ = 0, count_ = 0;
  std::shared_ptr<LiveSession> live_;
  std::optional<LiveSession::BackgroundUpload> upload_;
  std::atomic<bool> cancelled_{false};
};

class CaptureService::ExportWriter : public grpc::ServerWriteReactor<pb::ExportChunk> {
 public:
  ExportWriter(CaptureService* service, grpc::CallbackServerContext* context, const pb::ExportRequest& request)
      : service_(service), request_(request) {
    if (grpc::Status auth = service_->Authorize(context); !auth.ok()) {
      Finish(auth);
      return;
    }
    StatusOr<std::unique_ptr<StreamSlot>> slot = service_->OpenStream(context, false);
    if (!slot.ok()) {
      Finish(ToGrpc(slot.status()));
      return;
    }
    slot_ = std::move(*slot);
    service_->Work([this] { Next(); });
  }

  void OnWriteDone(bool ok) override {
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "export: the client went away"));
    service_->Work([this] { Next(); });
  }
  void OnCancel() override { cancelled_.store(true); }
  void OnDone() override { delete this; }

 private:
  // On a worker: opens the export (first time), then writes its next chunk
  // or finishes.
  void Next() {
    if (cancelled_.load()) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "export: cancelled"));
    out_.Clear();
    if (!exporter_) {
      StatusOr<ExportFormat> format = ToExportFormat(request_.format());
      if (!format.ok()) return Finish(ToGrpc(format.status()));
      StatusOr<std::unique_ptr<Exporter>> e =
          Exporter::Open(*service_->sessions_->store(), request_.session_id(), request_.track(), *format);
      if (!e.ok()) return Finish(ToGrpc(e.status()));
      exporter_ = std::move(*e);
      out_.set_content_type(exporter_->info().content_type);
      out_.set_filename(exporter_->info().filename);
    }
    StatusOr<std::string> chunk = exporter_->Next();
    if (!chunk.ok()) return Finish(ToGrpc(chunk.status()));
    if (chunk->empty() && !first_) return Finish(grpc::Status::OK);
    first_ = false;  // an empty file is still one chunk: its name and type
    out_.set_data(std::move(*chunk));
    StartWrite(&out_);
  }

  CaptureService* service_;
  const pb::ExportRequest request_;
  std::unique_ptr<StreamSlot> slot_;
  std::unique_ptr<Exporter> exporter_;
  pb::ExportChunk out_;
  bool first_ = true;
  std::atomic<bool> cancelled_{false};
};

grpc::ServerReadReactor<grpc::ByteBuffer>* CaptureService::NewBackgroundReader(grpc::CallbackServerContext* c,
                                                                               grpc::ByteBuffer* reply) {
  return new BackgroundReader(this, c, reply);
}

grpc::ServerWriteReactor<pb::ExportChunk>* CaptureService::NewExportWriter(grpc::CallbackServerContext* c,
                                                                           const pb::ExportRequest* r) {
  return new ExportWriter(this, c, *r);
}

}  // namespace voxcap
