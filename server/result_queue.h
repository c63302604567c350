// Where a session's results go: the queue of results one uploading stream
// is owed (in order, after each is stored) and a live subscriber's bounded
// buffer. Both are filled by the session's last stage and drained by the
// stream's or the subscriber's writer.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "proto/voxcap.pb.h"

namespace voxcap {

namespace pb = ::voxcap::v1;
using ResultPtr = std::shared_ptr<const pb::FrameResult>;

// One result as every live subscriber of a session gets it: the message,
// and its encodings made once, by the first subscriber that needs one, and
// shared by the rest (200 WebSocket viewers cost one JSON encoding a frame,
// not 200; Beast chat-multi's shared message).
class Published {
 public:
  explicit Published(ResultPtr r) : result_(std::move(r)) {}
  const pb::FrameResult& result() const { return *result_; }
  // `encode(result())`, computed on the first call; thread-safe.
  const std::string& Json(const std::function<std::string(const pb::FrameResult&)>& encode) const {
    std::call_once(json_once_, [&] { json_ = encode(*result_); });
    return json_;
  }

 private:
  ResultPtr result_;
  mutable std::once_flag json_once_;
  mutable std::string json_;
};
using PublishedPtr = std::shared_ptr<const Published>;

// The results one uploading stream is owed, in order. The session pushes;
// the stream's writer pops. Never blocks the session: the number owed is
// bounded by the session's queue depth plus the frames in flight.
class ResultQueue {
 public:
  void Expect();           // one more frame set submitted
  void Forget();           // a submitted frame set was dropped (no result)
  void Push(ResultPtr r);  // its result
  // Waits for the next result; false when nothing is owed any more and
  // `finished` was called, or on Cancel().
  bool Pop(ResultPtr* r);
  // Without waiting: the next result when one is ready.
  bool TryPop(ResultPtr* r);
  // Finish() was called and nothing more will come (every owed result was
  // taken, or the queue was cancelled).
  bool Drained() const;
  void Finish();  // no more Expect() calls
  void Cancel();  // the stream is gone: drop what comes
  int64_t owed() const;
  // Called (outside the lock, on the pushing thread) after each Push and
  // Forget: lets an event-driven reader (an HTTP upload) answer without a
  // thread waiting in Pop. It must not block.
  void SetNotify(std::function<void()> notify);

 private:
  void Settle(ResultPtr r);
  std::function<void()> notify_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<ResultPtr> ready_;
  int64_t owed_ = 0;
  bool finished_ = false, cancelled_ = false;
};

// A live subscriber's bounded buffer: the oldest results go when it is full.
class Subscription {
 public:
  explicit Subscription(int capacity) : capacity_(capacity) {}
  void Push(const PublishedPtr& r);
  // Waits up to `timeout` for a result; false on timeout or when closed and
  // empty (check closed()). `skipped` gets how many results this
  // subscriber has lost so far (the oldest go when the buffer is full).
  bool Pop(PublishedPtr* r, int64_t* skipped, std::chrono::milliseconds timeout);
  void Close();
  bool closed() const;
  // Called (outside the lock, on the pushing thread) after each Push and on
  // Close: lets an event-driven writer (the WebSocket) wake up.
  void SetNotify(std::function<void()> notify);

 private:
  const int capacity_;
  std::function<void()> notify_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<PublishedPtr> buf_;
  int64_t skipped_ = 0;
  bool closed_ = false;
};

}  // namespace voxcap
