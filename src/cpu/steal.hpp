// Loops over independent iterations (image rows, runs of pixels) split
// between the threads in contiguous segments, as schedule(static), where a
// thread that has finished its own segment takes chunks from the far end of
// the segment with the most left. With schedule(static) every thread waits
// for the slowest: on the 2-core VM one vCPU runs at times 1.5-1.8x slower
// than the other, and the rows of one half of an image can cost more than
// those of the other (the fill's holes, the albedo's cache misses). An
// interleaved or dynamic schedule balances too, but loses each thread's
// contiguous stream (the fill 3.3 -> 3.95 ms with rows interleaved by 16).
//
//   StealSegments steal(n, chunk);
//   #pragma omp parallel num_threads(steal.threads())
//   for (StealRange r(steal); r.next();)
//     for (int64_t i = r.begin; i < r.end; ++i) ...
//
// The body stays in the parallel region itself, as with `omp parallel for`
// (in a lambda, its captured values are read through the closure, which
// any store may alias: the loops were no longer vectorized, the pyramid
// 0.4 -> 2.0 ms). What a loop computes must not depend on which thread runs
// an iteration (each writes its own outputs; integer counts may be summed
// in any order), so the results are those of any thread count.
//
// Used by every image stage: the pyramid, the level maps, the occlusion
// test, the albedo words, every pass of the fill, the shading (the
// projection balances its bands by measured cost). `ssvis bench`,
// alternating with the static split while the VM's threads ran 1.13-1.5x
// apart: the fill 5.79, 5.95, 5.46 -> 5.80, 5.21, 4.72 ms, the pyramid
// 0.66-0.80 -> 0.63-0.68, the frame 17.7, 18.1, 15.9 -> 17.6, 16.3, 14.8;
// with equal threads, within noise. The occlusion test, which ran
// schedule(dynamic, 8) (its rows differ most in cost), 4.24, 3.90, 3.69 ->
// 3.68, 3.58, 3.22 ms: the same balance with each thread's rows contiguous.
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

namespace ssvis {

constexpr int kStealMaxThreads = 64;  // the most threads such a loop takes
constexpr int64_t kStealRows = 8;     // rows a chunk, for loops over image rows

// Tests only: thread 0 sleeps this long before each chunk of its own
// segment, so that the others take from it.
inline std::atomic<int> g_steal_test_delay_us{0};

class StealSegments {
 public:
  // [0, n) in chunks of `chunk` (at least 1) iterations, for at most
  // omp_get_max_threads() threads (and kStealMaxThreads), no more than
  // there are chunks.
  StealSegments(int64_t n, int64_t chunk) : n_(std::max<int64_t>(0, n)), chunk_(std::max<int64_t>(1, chunk)) {
    const int most = std::clamp(omp_get_max_threads(), 1, kStealMaxThreads);
    threads_ = int(std::clamp<int64_t>((n_ + chunk_ - 1) / chunk_, 1, most));
    if (n_ >= (int64_t(1) << 32)) threads_ = 1;  // beyond a segment's 32-bit ends: one thread, one range
    for (int k = 0; k < threads_; ++k)
      seg_[k].range.store(pack(uint64_t(n_ * k / threads_), uint64_t(n_ * (k + 1) / threads_)),
                          std::memory_order_relaxed);
  }
  StealSegments(const StealSegments&) = delete;
  StealSegments& operator=(const StealSegments&) = delete;

  int threads() const { return threads_; }

 private:
  friend class StealRange;
  struct alignas(64) Segment {  // [lo, hi) in one word, lo in the low half; a cache line each
    std::atomic<uint64_t> range{0};
  };
  static uint64_t pack(uint64_t lo, uint64_t hi) { return lo | hi << 32; }

  // Up to chunk_ iterations from the front (the owner) or the back (the
  // others) of segment k; false when it is empty.
  bool take(int k, bool front, int64_t& a, int64_t& b) {
    std::atomic<uint64_t>& s = seg_[k].range;
    uint64_t r = s.load(std::memory_order_relaxed);
    for (;;) {
      const int64_t lo = int64_t(r & 0xffffffffu), hi = int64_t(r >> 32);
      if (lo >= hi) return false;
      const int64_t m = std::min(chunk_, hi - lo);
      const uint64_t next = front ? pack(uint64_t(lo + m), uint64_t(hi)) : pack(uint64_t(lo), uint64_t(hi - m));
      if (s.compare_exchange_weak(r, next, std::memory_order_relaxed)) {
        a = front ? lo : hi - m, b = front ? lo + m : hi;
        return true;
      }
    }
  }
  // The segment with the most left, -1 when all are empty.
  int fullest() const {
    int best = -1;
    int64_t most = 0;
    for (int v = 0; v < threads_; ++v) {
      const uint64_t r = seg_[v].range.load(std::memory_order_relaxed);
      const int64_t left = int64_t(r >> 32) - int64_t(r & 0xffffffffu);
      if (left > most) most = left, best = v;
    }
    return best;
  }

  int64_t n_, chunk_;
  int threads_ = 1;
  Segment seg_[kStealMaxThreads];
};

// The calling thread's ranges, one per next(): its own segment from the
// front, then chunks from the back of the fullest other one. In a region
// with fewer threads than asked, the segments of the missing ones are taken
// by those present; outside any region, one thread takes them all.
class StealRange {
 public:
  explicit StealRange(StealSegments& s) : s_(s), k_(std::min(omp_get_thread_num(), s.threads() - 1)) {}
  bool next() {
    if (own_) {
      if (k_ == 0 && g_steal_test_delay_us.load(std::memory_order_relaxed) > 0)
        std::this_thread::sleep_for(std::chrono::microseconds(g_steal_test_delay_us.load(std::memory_order_relaxed)));
      if (s_.take(k_, true, begin, end)) return true;
      own_ = false;
    }
    for (int v; (v = s_.fullest()) >= 0;)
      if (s_.take(v, false, begin, end)) return true;
    return false;
  }
  int64_t begin = 0, end = 0;  // the range next() gave

 private:
  StealSegments& s_;
  int k_;
  bool own_ = true;
};

}  // namespace ssvis
