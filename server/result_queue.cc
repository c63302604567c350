#include "server/result_queue.h"

namespace voxcap {

void ResultQueue::Expect() {
  std::lock_guard<std::mutex> l(mu_);
  ++owed_;
}

// One owed result fewer (and `r` ready, when there is one); the waiting
// reader and the notify hear of it, the notify outside the lock.
void ResultQueue::Settle(ResultPtr r) {
  std::function<void()> notify;
  {
    std::lock_guard<std::mutex> l(mu_);
    --owed_;
    if (r && !cancelled_) ready_.push_back(std::move(r));
    cv_.notify_all();
    notify = notify_;
  }
  if (notify) notify();
}

void ResultQueue::Forget() { Settle(nullptr); }
void ResultQueue::Push(ResultPtr r) { Settle(std::move(r)); }

void ResultQueue::SetNotify(std::function<void()> notify) {
  std::lock_guard<std::mutex> l(mu_);
  notify_ = std::move(notify);
}

bool ResultQueue::Pop(ResultPtr* r) {
  std::unique_lock<std::mutex> l(mu_);
  cv_.wait(l, [&] { return cancelled_ || !ready_.empty() || (finished_ && owed_ == 0); });
  if (cancelled_ || ready_.empty()) return false;
  *r = std::move(ready_.front());
  ready_.pop_front();
  return true;
}

bool ResultQueue::TryPop(ResultPtr* r) {
  std::lock_guard<std::mutex> l(mu_);
  if (cancelled_ || ready_.empty()) return false;
  *r = std::move(ready_.front());
  ready_.pop_front();
  return true;
}

bool ResultQueue::Drained() const {
  std::lock_guard<std::mutex> l(mu_);
  return cancelled_ || (finished_ && owed_ == 0 && ready_.empty());
}

void ResultQueue::Finish() {
  std::lock_guard<std::mutex> l(mu_);
  finished_ = true;
  cv_.notify_all();
}

void ResultQueue::Cancel() {
  std::lock_guard<std::mutex> l(mu_);
  cancelled_ = true;
  ready_.clear();
  cv_.notify_all();
}

int64_t ResultQueue::owed() const {
  std::lock_guard<std::mutex> l(mu_);
  return owed_;
}

void Subscription::Push(const PublishedPtr& r) {
  std::function<void()> notify;
  {
    std::lock_guard<std::mutex> l(mu_);
    if (closed_) return;
    if (static_cast<int>(buf_.size()) >= capacity_) {
      buf_.pop_front();
      ++skipped_;
    }
    buf_.push_back(r);
    cv_.notify_all();
    notify = notify_;
  }
  if (notify) notify();
}

void Subscription::SetNotify(std::function<void()> notify) {
  std::lock_guard<std::mutex> l(mu_);
  notify_ = std::move(notify);
}

bool Subscription::Pop(PublishedPtr* r, int64_t* skipped, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> l(mu_);
  if (timeout.count() > 0 && !cv_.wait_for(l, timeout, [&] { return closed_ || !buf_.empty(); })) {
    return false;
  }
  if (buf_.empty()) return false;
  *r = std::move(buf_.front());
  buf_.pop_front();
  *skipped = skipped_;
  return true;
}

void Subscription::Close() {
  std::function<void()> notify;
  {
    std::lock_guard<std::mutex> l(mu_);
    closed_ = true;
    cv_.notify_all();
    notify = std::move(notify_);
    notify_ = nullptr;
  }
  if (notify) notify();
}

bool Subscription::closed() const {
  std::lock_guard<std::mutex> l(mu_);
  return closed_ && buf_.empty();
}

}  // namespace voxcap
