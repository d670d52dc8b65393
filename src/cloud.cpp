#include "ssvis/cloud.hpp"

#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <numeric>
#include <string>

#include "ssvis/error.hpp"
#include "ssvis/image.hpp"

namespace ssvis {

Bounds PointCloud::bounds() const {
  Bounds b;
  if (positions.empty()) return b;
  float lo[3] = {positions[0].x, positions[0].y, positions[0].z};
  float hi[3] = {lo[0], lo[1], lo[2]};
  for (const Vec3f& p : positions) {
    lo[0] = std::min(lo[0], p.x), hi[0] = std::max(hi[0], p.x);
    lo[1] = std::min(lo[1], p.y), hi[1] = std::max(hi[1], p.y);
    lo[2] = std::min(lo[2], p.z), hi[2] = std::max(hi[2], p.z);
  }
  for (int i = 0; i < 3; ++i) {
    b.min[i] = offset[i] + lo[i];
    b.max[i] = offset[i] + hi[i];
  }
  return b;
}

namespace {

// Spreads the low 21 bits of v to every third bit.
uint64_t spread3(uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffull;
  v = (v | v << 16) & 0x1f0000ff0000ffull;
  v = (v | v << 8) & 0x100f00f00f00f00full;
  v = (v | v << 4) & 0x10c30c30c30c30c3ull;
  v = (v | v << 2) & 0x1249249249249249ull;
  return v;
}

// v[i] = v[order[i]], through `scratch` (room for v's values).
template <class T>
void permute(std::vector<T>& v, const std::vector<uint32_t>& order, void* scratch) {
  if (v.empty()) return;
  T* const out = static_cast<T*>(scratch);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(order.size()); ++i) out[size_t(i)] = v[order[size_t(i)]];
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(order.size()); ++i) v[size_t(i)] = out[size_t(i)];
}

// Words into ascending order of their bits from `low` up, words equal there
// in the order they come: a least significant digit first radix sort, 11
// bits a pass from bit `low` to the words' highest set bit, a pass whose
// digit is the same in every word skipped. Each pass in parallel: the
// threads count the digits of fixed shares of the words, then each moves
// its share from offsets that put the shares in order, so the result does
// not depend on the thread count. `b`: room for as many words. Returns a or
// b, whichever holds the sorted words.
uint64_t* radix_sort(uint64_t* a, uint64_t* b, size_t n, int low) {
  constexpr int kBits = 11;
  constexpr size_t kBuckets = size_t(1) << kBits;
  uint64_t any = 0;
#pragma omp parallel for reduction(| : any) schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) any |= a[size_t(i)];
  const int top = 64 - std::countl_zero(any);
  std::vector<size_t> count;
  for (int shift = low; shift < top; shift += kBits) {
    bool skip = false;
#pragma omp parallel
    {
      const size_t t = size_t(omp_get_thread_num()), nt = size_t(omp_get_num_threads());
#pragma omp single
      count.assign(nt * kBuckets, 0);
      const size_t i0 = n * t / nt, i1 = n * (t + 1) / nt;
      size_t* c = count.data() + t * kBuckets;
      for (size_t i = i0; i < i1; ++i) ++c[(a[i] >> shift) & (kBuckets - 1)];
#pragma omp barrier
#pragma omp single
      {
        // Offsets: digit by digit, and within a digit thread by thread.
        size_t at = 0, largest = 0;
        for (size_t d = 0; d < kBuckets; ++d) {
          size_t in_digit = 0;
          for (size_t u = 0; u < nt; ++u) {
            const size_t k = count[u * kBuckets + d];
            count[u * kBuckets + d] = at;
            at += k, in_digit += k;
          }
          largest = std::max(largest, in_digit);
        }
        skip = largest == n;  // every word has this digit: the order stays
      }
      if (!skip)
        for (size_t i = i0; i < i1; ++i) b[c[(a[i] >> shift) & (kBuckets - 1)]++] = a[i];
    }
    if (!skip) std::swap(a, b);
  }
  return a;
}

// A buffer from allocate_big (in 2 MiB pages: in 4 KiB pages the faults of
// the sort's buffers took most of its time), its values not initialized.
struct Scratch {
  explicit Scratch(size_t bytes) : bytes(bytes), p(allocate_big(bytes)) {}
  ~Scratch() { free_big(p, bytes); }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
  size_t bytes;
  void* p;
};

}  // namespace

std::vector<uint32_t> sort_morton(PointCloud& c) {
  const size_t n = c.size();
  if ((!c.colors.empty() && c.colors.size() != n) || (!c.intensity.empty() && c.intensity.size() != n))
    throw Error(ErrorKind::Internal, "sort_morton: " + std::to_string(n) + " positions but " +
                                         std::to_string(c.colors.size()) + " colors and " +
                                         std::to_string(c.intensity.size()) + " intensities");
  std::vector<uint32_t> order(n);  // (filled from the sorted words below)
  if (n < 2) {
    std::iota(order.begin(), order.end(), 0u);
    return order;
  }
  // The bounds of the finite coordinates; a coordinate that is not finite
  // takes the curve's last cell on its axis (the first for -inf).
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (const Vec3f& p : c.positions) {
    const float v[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; ++k)
      if (std::isfinite(v[k])) lo[k] = std::min(lo[k], v[k]), hi[k] = std::max(hi[k], v[k]);
  }
  for (int k = 0; k < 3; ++k)
    if (!(lo[k] <= hi[k])) lo[k] = hi[k] = 0;  // no finite value on this axis
  // One scale for all axes keeps the curve's cells cubic (2^21 a side).
  constexpr uint64_t kLast = (1u << 21) - 1;
  const float ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30f});
  const double s = double(kLast) / double(ext);
  auto cell = [&](float v, int k) {
    const double q = double(v - lo[k]) * s;  // NaN or +-inf where v is not finite
    return q >= 0 && q < double(kLast) ? uint64_t(q) : q >= 0 || std::isnan(q) ? kLast : 0;
  };
  auto code = [&](size_t i) {  // the 63-bit Morton code of point i's cell
    const Vec3f p = c.positions[i];
    return spread3(cell(p.x, 0)) | spread3(cell(p.y, 1)) << 1 | spread3(cell(p.z, 2)) << 2;
  };
  // The points in order of their code, equal codes by index. Each point's
  // word holds the top bits of its code above its index (10M points: 24
  // bits of index under the code's top 40, cells of 2^13 a side, 1 mm in
  // an 8 m room), so that one sort of 64-bit words, 4 passes of a radix
  // sort, orders them but for points whose codes share those bits: the
  // runs of such points (seldom more than one or two) are then put in the
  // full code's order one by one. Words, not (code, index) pairs: half the
  // bytes to move, and 4 passes, not 6 (sort_morton at 10M points 1.0-1.1
  // -> 0.5 s in a slow minute; docs/performance.md, twentieth round).
  const int index_bits = std::max(1, int(std::bit_width(uint64_t(n - 1))));
  const int top_bits = std::min(63, 64 - index_bits);
  // One buffer for the words and the sort's second copy, then for the
  // permutes' values (12 bytes a point at most): the kernel zeroes each
  // fresh page, and fresh buffers for each step took that time twice.
  Scratch scratch(2 * n * sizeof(uint64_t));
  uint64_t* const words = static_cast<uint64_t*>(scratch.p);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) words[size_t(i)] = code(size_t(i)) >> (63 - top_bits) << index_bits | uint64_t(i);
  uint64_t* const sorted = radix_sort(words, words + n, n, index_bits);
  const uint64_t index_mask = (uint64_t(1) << index_bits) - 1;
  if (top_bits < 63) {
    // Each thread the runs that start in its share of the words (a run that
    // starts before it belongs to the thread before).
#pragma omp parallel
    {
      const size_t t = size_t(omp_get_thread_num()), nt = size_t(omp_get_num_threads());
      size_t a = n * t / nt;
      const size_t end = n * (t + 1) / nt;
      while (a > 0 && a < end && (sorted[a] >> index_bits) == (sorted[a - 1] >> index_bits)) ++a;
      std::vector<std::pair<uint64_t, uint64_t>> run;  // (code, word)
      while (a < end) {
        size_t b = a + 1;
        while (b < n && (sorted[b] >> index_bits) == (sorted[a] >> index_bits)) ++b;
        if (b - a > 1) {
          run.clear();
          for (size_t i = a; i < b; ++i) run.emplace_back(code(size_t(sorted[i] & index_mask)), sorted[i]);
          std::sort(run.begin(), run.end());  // by code, then (the word's low bits) by index
          for (size_t i = a; i < b; ++i) sorted[i] = run[i - a].second;
        }
        a = b;
      }
    }
  }
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) order[size_t(i)] = uint32_t(sorted[size_t(i)] & index_mask);
  static_assert(sizeof(Vec3f) <= 2 * sizeof(uint64_t));
  permute(c.positions, order, scratch.p);
  permute(c.colors, order, scratch.p);
  permute(c.intensity, order, scratch.p);
  return order;
}

}  // namespace ssvis
