// CancelToken (cpp/include/mmnav/cancel.hpp): rate limit, owner-thread-only
// checks, latching, and exception safety.
#include "mmnav/cancel.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>

using mmnav::CancelToken;
using mmnav::Cancelled;
using std::chrono::milliseconds;
using std::chrono::steady_clock;

TEST(CancelToken, EmptyCheckNeverCancels) {
  CancelToken token;
  EXPECT_FALSE(token.active());
  for (int i = 0; i < 1000; ++i) EXPECT_FALSE(token.cancelled());
  EXPECT_NO_THROW(token.throw_if_cancelled());
}

TEST(CancelToken, CheckRunsAtMostOncePerPeriod) {
  int calls = 0;
  CancelToken token([&] { return ++calls, false; }, milliseconds(10));
  const auto start = steady_clock::now();
  long long polls = 0;
  while (steady_clock::now() - start < milliseconds(55)) {
    EXPECT_FALSE(token.cancelled());
    ++polls;
  }
  const double elapsed_ms =
      std::chrono::duration<double, std::milli>(steady_clock::now() - start).count();
  EXPECT_GT(polls, 1000);
  EXPECT_GE(calls, 1);                                        // the first poll runs it at once
  EXPECT_LE(calls, static_cast<int>(elapsed_ms / 10.0) + 1);  // then once per 10 ms at most
}

TEST(CancelToken, CancelLatchesAndThrows) {
  int calls = 0;
  CancelToken token([&] { return ++calls >= 3; }, std::chrono::microseconds(0));
  EXPECT_FALSE(token.cancelled());
  EXPECT_FALSE(token.cancelled());
  EXPECT_THROW(token.throw_if_cancelled(), Cancelled);
  EXPECT_TRUE(token.cancelled());
  EXPECT_EQ(calls, 3);  // latched: the check is not asked again
}

TEST(CancelToken, OnlyTheOwnerThreadRunsTheCheckOthersSeeTheLatch) {
  std::atomic<int> calls{0};
  std::atomic<bool> stop{false};
  CancelToken token([&] { return ++calls, stop.load(); }, std::chrono::microseconds(0));
  bool worker_saw = true;
  std::thread worker([&] {
    for (int i = 0; i < 1000; ++i) worker_saw = worker_saw && !token.cancelled();
  });
  worker.join();
  EXPECT_TRUE(worker_saw);
  EXPECT_EQ(calls.load(), 0);  // the worker never ran the check
  stop = true;
  EXPECT_TRUE(token.cancelled());  // the owner runs it and latches
  bool latched = false;
  std::thread after([&] { latched = token.cancelled(); });
  after.join();
  EXPECT_TRUE(latched);
  EXPECT_EQ(calls.load(), 1);
}

TEST(CancelToken, ACheckThatThrowsCancelsInsteadOfEscaping) {
  CancelToken token([]() -> bool { throw std::runtime_error("check failed"); });
  bool result = false;
  EXPECT_NO_THROW(result = token.cancelled());
  EXPECT_TRUE(result);
  EXPECT_THROW(token.throw_if_cancelled(), Cancelled);
}
