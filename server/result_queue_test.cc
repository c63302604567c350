#include "server/result_queue.h"

#include <atomic>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace voxcap {
namespace {

ResultPtr Result(int64_t frame) {
  auto r = std::make_shared<pb::FrameResult>();
  r->set_frame(frame);
  return r;
}

TEST(ResultQueue, DeliversInOrderAndEndsWhenNothingIsOwed) {
  ResultQueue q;
  for (int f = 0; f < 3; ++f) q.Expect();
  EXPECT_EQ(q.owed(), 3);
  std::thread producer([&] {
    for (int f = 0; f < 3; ++f) q.Push(Result(f));
  });
  q.Finish();
  std::vector<int64_t> got;
  ResultPtr r;
  while (q.Pop(&r)) got.push_back(r->frame());
  producer.join();
  EXPECT_EQ(got, (std::vector<int64_t>{0, 1, 2}));
  EXPECT_EQ(q.owed(), 0);
}

TEST(ResultQueue, ForgetAndCancelRelease) {
  ResultQueue q;
  q.Expect();
  q.Expect();
  q.Forget();  // one was dropped by the session: no result will come
  q.Push(Result(9));
  q.Finish();
  ResultPtr r;
  ASSERT_TRUE(q.Pop(&r));
  EXPECT_EQ(r->frame(), 9);
  EXPECT_FALSE(q.Pop(&r));
  // A cancelled queue wakes a waiting reader, and drops what comes later.
  ResultQueue c;
  c.Expect();
  std::thread reader([&] {
    ResultPtr x;
    EXPECT_FALSE(c.Pop(&x));
  });
  c.Cancel();
  reader.join();
  c.Push(Result(1));
  ResultPtr x;
  EXPECT_FALSE(c.Pop(&x));
}

TEST(Subscription, KeepsTheNewestAndCountsWhatItSkipped) {
  Subscription s(3);
  std::atomic<int> notified{0};
  s.SetNotify([&] { notified.fetch_add(1); });
  for (int f = 0; f < 5; ++f) s.Push(std::make_shared<const Published>(Result(f)));
  EXPECT_EQ(notified.load(), 5);
  PublishedPtr r;
  int64_t skipped = -1;
  ASSERT_TRUE(s.Pop(&r, &skipped, std::chrono::milliseconds(0)));
  EXPECT_EQ(r->result().frame(), 2);  // 0 and 1 went when the buffer was full
  EXPECT_EQ(skipped, 2);
  ASSERT_TRUE(s.Pop(&r, &skipped, std::chrono::milliseconds(0)));
  EXPECT_EQ(r->result().frame(), 3);
  EXPECT_EQ(skipped, 2);  // the running total
  ASSERT_TRUE(s.Pop(&r, &skipped, std::chrono::milliseconds(0)));
  EXPECT_FALSE(s.Pop(&r, &skipped, std::chrono::milliseconds(0)));  // empty: a timeout
  EXPECT_FALSE(s.closed());
  s.Close();
  EXPECT_TRUE(s.closed());
  EXPECT_EQ(notified.load(), 6);
  EXPECT_FALSE(s.Pop(&r, &skipped, std::chrono::milliseconds(1000)));  // closed: at once
}

TEST(Published, EncodesOnceForEverySubscriber) {
  auto p = std::make_shared<const Published>(Result(7));
  std::atomic<int> encodes{0};
  auto encode = [&](const pb::FrameResult& m) {
    encodes.fetch_add(1);
    return "frame " + std::to_string(m.frame());
  };
  std::vector<std::thread> viewers;
  std::vector<const std::string*> seen(8);
  for (int v = 0; v < 8; ++v) viewers.emplace_back([&, v] { seen[v] = &p->Json(encode); });
  for (std::thread& t : viewers) t.join();
  EXPECT_EQ(encodes.load(), 1);
  for (const std::string* s : seen) EXPECT_EQ(s, seen[0]);  // the same bytes, shared
  EXPECT_EQ(*seen[0], "frame 7");
}

}  // namespace
}  // namespace voxcap
