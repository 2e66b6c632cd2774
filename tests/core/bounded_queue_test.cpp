#include "hybridtrack/core/bounded_queue.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

namespace hybridtrack {
namespace {

using std::chrono::milliseconds;

TEST(BoundedQueue, KeepsOrderAndDropsTheOldestWhenFull) {
  BoundedQueue<int> q(3);
  EXPECT_TRUE(q.push(1));
  EXPECT_TRUE(q.push(2));
  EXPECT_TRUE(q.push(3));
  EXPECT_FALSE(q.push(4));  // 1 dropped
  EXPECT_EQ(q.dropped(), 1u);
  int v = 0;
  for (const int expected : {2, 3, 4}) {
    ASSERT_TRUE(q.pop(v, milliseconds(0)));
    EXPECT_EQ(v, expected);
  }
  EXPECT_FALSE(q.pop(v, milliseconds(1)));
}

TEST(BoundedQueue, PushWaitBlocksWhileFullAndLosesNothing) {
  BoundedQueue<int> q(2);
  std::atomic<int> pushed{0};
  std::thread producer([&] {
    for (int i = 0; i < 1000; ++i) {
      ASSERT_TRUE(q.push_wait(i));
      pushed.store(i + 1);
    }
  });
  // The producer cannot get more than the capacity ahead of the consumer.
  std::this_thread::sleep_for(milliseconds(20));
  EXPECT_LE(pushed.load(), 2);
  int v = -1;
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(q.pop(v, milliseconds(2000)));
    EXPECT_EQ(v, i);
  }
  producer.join();
  EXPECT_EQ(q.dropped(), 0u);
}

TEST(BoundedQueue, CloseReleasesAWaitingProducerAndRefusesPushes) {
  BoundedQueue<int> q(1);
  ASSERT_TRUE(q.push(0));
  std::atomic<bool> returned{false};
  std::atomic<bool> result{true};
  std::thread producer([&] {
    result.store(q.push_wait(1));
    returned.store(true);
  });
  std::this_thread::sleep_for(milliseconds(20));
  EXPECT_FALSE(returned.load());
  q.close();
  producer.join();
  EXPECT_FALSE(result.load());
  EXPECT_FALSE(q.push(2));
  int v = -1;
  ASSERT_TRUE(q.pop(v, milliseconds(0)));  // what was queued before the close is drained
  EXPECT_EQ(v, 0);
  EXPECT_FALSE(q.pop(v, milliseconds(0)));
}

}  // namespace
}  // namespace hybridtrack
