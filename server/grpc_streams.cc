// The two long-lived calls on gRPC's callback API: StreamFrames (frame sets
// in, results out) and Subscribe (a session's results to a viewer). No
// thread is held by either: gRPC calls the reactor when a read or write is
// done, the session calls it when a result is stored or its queue has room.
//
// Lifetime: gRPC deletes a reactor after OnDone; the session's callbacks may
// come later, so they hold a shared `Link` and find the reactor through it
// (null once it is done), under the link's lock.
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "server/grpc_service.h"
#include "server/log.h"

namespace voxcap {

namespace {

template <typename Reactor>
struct Link {
  std::recursive_mutex mu;  // recursive: a gRPC Start* may run a reaction inline
  Reactor* reactor = nullptr;

  // A callback that runs `f(reactor)` under the lock while the reactor lives
  // (and does nothing after).
  template <typename F>
  static std::function<void()> Bind(const std::shared_ptr<Link>& link, F f) {
    return [weak = std::weak_ptr<Link>(link), f] {
      if (auto l = weak.lock()) {
        std::lock_guard<std::recursive_mutex> g(l->mu);
        if (l->reactor) f(l->reactor);
      }
    };
  }
};

}  // namespace

class CaptureService::FrameStream : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  FrameStream(CaptureService* service, grpc::CallbackServerContext* context)
      : service_(service), context_(context), link_(std::make_shared<Link<FrameStream>>()) {
    link_->reactor = this;
    if (grpc::Status open = service_->OpenCall(context_, true, &slot_); !open.ok()) {
      finished_ = true;
      Finish(open);
      return;
    }
    sink_->SetNotify(Link<FrameStream>::Bind(link_, [](FrameStream* s) { s->PumpLocked(); }));
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    reading_ = true;
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    reading_ = false;
    if (!ok) return EndReads(grpc::Status::OK);  // the client is done sending (or gone)
    slot_->Touch();
    if (grpc::Status next = input_.Next(&in_, service_->sessions_); !next.ok()) return EndReads(next);
    OfferLocked();
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    writing_ = false;
    out_.Clear();
    if (!ok) {
      sink_->Cancel();  // the client is gone; the session goes on
      write_failed_ = true;
    }
    PumpLocked();
  }

  void OnCancel() override {
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    cancelled_ = true;
    sink_->Cancel();
    PumpLocked();
  }

  void OnDone() override {
    {
      std::lock_guard<std::recursive_mutex> l(link_->mu);
      link_->reactor = nullptr;
    }
    sink_->SetNotify(nullptr);
    delete this;
  }

 private:
  // Hands the frame set to the session; when its queue is full, waits
  // (without a thread) to be told there is room, then offers again.
  void OfferLocked() {
    std::function<void()> retry = Link<FrameStream>::Bind(link_, [](FrameStream* s) { s->RetryLocked(); });
    CaptureService* service = service_;
    // Called under the session's lock: it only hands the retry on.
    StatusOr<bool> accepted = input_.live()->Offer(input_.frames(), sink_, [service, retry] { service->Post(retry); });
    if (!accepted.ok()) return EndReads(ToGrpc(accepted.status()));
    if (*accepted) ReadNextLocked();
    // else: RetryLocked runs when there is room
  }

  void RetryLocked() {
    if (cancelled_ || reads_done_) return;
    OfferLocked();
  }

  void ReadNextLocked() {
    if (cancelled_) return EndReads(grpc::Status::OK);
    reading_ = true;
    StartRead(&in_);
  }

  // No more frame sets: the results of what was accepted are still sent,
  // then `status`.
  void EndReads(grpc::Status status) {
    if (!reads_done_) {
      reads_done_ = true;
      if (status_.ok()) status_ = std::move(status);
      sink_->Finish();
    }
    PumpLocked();
  }

  // Writes the next stored result, or finishes once nothing more is owed.
  void PumpLocked() {
    if (finished_ || writing_) return;
    if (!cancelled_ && !write_failed_) {
      ResultPtr r;
      if (sink_->TryPop(&r)) {
        bool own = false;
        if (!grpc::SerializationTraits<pb::FrameResult>::Serialize(*r, &out_, &own).ok()) {
          LogError("grpc_serialize", {{"what", "FrameResult"}});
        }
        writing_ = true;
        StartWrite(&out_);
        return;
      }
    }
    // Cancelled or broken: finish as soon as no read or write is out.
    const bool gone = cancelled_ || write_failed_;
    if ((gone && !reading_) || (reads_done_ && sink_->Drained())) {
      finished_ = true;
      if (gone) {
        Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
      } else {
        Finish(status_);
      }
    }
  }

  CaptureService* service_;
  grpc::CallbackServerContext* context_;
  std::shared_ptr<Link<FrameStream>> link_;
  std::unique_ptr<StreamSlot> slot_;
  std::shared_ptr<ResultQueue> sink_ = std::make_shared<ResultQueue>();
  StreamInput input_{"stream"};
  grpc::ByteBuffer in_, out_;
  grpc::Status status_;
  bool reading_ = false, writing_ = false, reads_done_ = false, cancelled_ = false, write_failed_ = false,
       finished_ = false;
};

class CaptureService::LiveWriter : public grpc::ServerWriteReactor<pb::FrameResult> {
 public:
  LiveWriter(CaptureService* service, grpc::CallbackServerContext* context, const pb::SubscribeRequest& request)
      : service_(service), link_(std::make_shared<Link<LiveWriter>>()) {
    link_->reactor = this;
    if (grpc::Status st = Open(context, request); !st.ok()) {
      finished_ = true;
      Finish(st);
      return;
    }
    sub_->SetNotify(Link<LiveWriter>::Bind(link_, [](LiveWriter* w) { w->PumpLocked(); }));
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    PumpLocked();
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    writing_ = false;
    current_.reset();
    copy_.reset();
    if (!ok) broken_ = true;
    PumpLocked();
  }

  void OnCancel() override {
    std::lock_guard<std::recursive_mutex> l(link_->mu);
    broken_ = true;
    PumpLocked();
  }

  void OnDone() override {
    {
      std::lock_guard<std::recursive_mutex> l(link_->mu);
      link_->reactor = nullptr;
    }
    if (sub_) {
      sub_->SetNotify(nullptr);
      live_->Unsubscribe(sub_);
    }
    delete this;
  }

 private:
  grpc::Status Open(grpc::CallbackServerContext* context, const pb::SubscribeRequest& request) {
    if (grpc::Status open = service_->OpenCall(context, false, &slot_); !open.ok()) return open;
    StatusOr<std::shared_ptr<LiveSession>> live = service_->sessions_->Live(request.session_id());
    if (!live.ok()) return ToGrpc(live.status());
    live_ = std::move(*live);
    StatusOr<std::shared_ptr<Subscription>> sub = live_->Subscribe();
    if (!sub.ok()) return ToGrpc(sub.status());
    sub_ = std::move(*sub);
    return grpc::Status::OK;
  }

  void PumpLocked() {
    if (finished_ || writing_) return;
    if (!broken_) {
      int64_t skipped = 0;
      if (sub_->Pop(&current_, &skipped, std::chrono::milliseconds(0))) {
        writing_ = true;
        if (skipped > 0) {
          copy_.emplace(current_->result());
          copy_->set_skipped_for_subscriber(skipped);
          StartWrite(&*copy_);
        } else {
          StartWrite(&current_->result());
        }
        return;
      }
      if (!sub_->closed()) return;  // woken again by the next result
    }
    finished_ = true;
    Finish(broken_ ? grpc::Status(grpc::StatusCode::CANCELLED, "the subscriber went away") : grpc::Status::OK);
  }

  CaptureService* service_;
  std::shared_ptr<Link<LiveWriter>> link_;
  std::unique_ptr<StreamSlot> slot_;
  std::shared_ptr<LiveSession> live_;
  std::shared_ptr<Subscription> sub_;
  PublishedPtr current_;                 // the result being written
  std::optional<pb::FrameResult> copy_;  // it with this subscriber's skip count
  bool writing_ = false, broken_ = false, finished_ = false;
};

CaptureService::BytesBidi* CaptureService::NewFrameStream(grpc::CallbackServerContext* c) {
  return new FrameStream(this, c);
}

grpc::ServerWriteReactor<pb::FrameResult>* CaptureService::NewLiveWriter(grpc::CallbackServerContext* c,
                                                                         const pb::SubscribeRequest* r) {
  return new LiveWriter(this, c, *r);
}

}  // namespace voxcap
