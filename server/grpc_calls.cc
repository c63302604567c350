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
    if (grpc::Status open = service_->OpenCall(context, true, &slot_); !open.ok()) {
      Finish(open);
    } else {
      StartRead(&in_);
    }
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
    if (grpc::Status next = input_.Next(&in_, service_->sessions_); !next.ok()) return Finish(next);
    if (!upload_) upload_.emplace(input_.live()->StartBackground());
    if (Status s = upload_->Add(input_.frames()); !s.ok()) return Finish(ToGrpc(s));
    in_.Clear();
    StartRead(&in_);
  }

  // On a worker: the client is done sending (or gone); the model is built
  // and stored, then the summary sent.
  void End() {
    if (cancelled_.load()) {
      return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "background: upload cancelled"));
    }
    if (!upload_ || upload_->frames() == 0) {
      return Finish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "background: no frame sets"));
    }
    const int frames = upload_->frames();
    if (Status s = input_.live()->SetBackground(std::move(*upload_)); !s.ok()) return Finish(ToGrpc(s));
    pb::BackgroundSummary out;
    out.set_session_id(input_.session());
    out.set_frames(frames);
    bool own = false;
    Finish(grpc::SerializationTraits<pb::BackgroundSummary>::Serialize(out, reply_, &own));
  }

  CaptureService* service_;
  grpc::ByteBuffer* reply_;
  std::unique_ptr<StreamSlot> slot_;
  grpc::ByteBuffer in_;
  StreamInput input_{"upload"};
  std::optional<LiveSession::BackgroundUpload> upload_;
  std::atomic<bool> cancelled_{false};
};

class CaptureService::ExportWriter : public grpc::ServerWriteReactor<pb::ExportChunk> {
 public:
  ExportWriter(CaptureService* service, grpc::CallbackServerContext* context, const pb::ExportRequest& request)
      : service_(service), request_(request) {
    if (grpc::Status open = service_->OpenCall(context, false, &slot_); !open.ok()) {
      Finish(open);
    } else {
      service_->Work([this] { Next(); });
    }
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
