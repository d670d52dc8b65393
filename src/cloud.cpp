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

// v[i] = v[order[i]], through a buffer in 2 MiB pages (see ImageData):
// with a new vector of 4 KiB pages its page faults took most of the time
// (0.40 -> 0.09 s for 10M points' positions and colors).
template <class T>
void permute(std::vector<T>& v, const std::vector<uint32_t>& order) {
  if (v.empty()) return;
  ImageData<T> out(v.size());
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(order.size()); ++i) out[size_t(i)] = v[order[size_t(i)]];
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(order.size()); ++i) v[size_t(i)] = out[size_t(i)];
}

// (key, index) pairs into ascending key order, equal keys in the order they
// come (so by index, as std::sort of the pairs gave): a least significant
// digit first radix sort, 11 bits a pass up to the keys' highest set bit, a
// pass whose digit is the same in every key skipped. Each pass in parallel:
// the threads count the digits of fixed shares of the pairs, then each moves
// its share from offsets that put the shares in order, so the result does
// not depend on the thread count. At 10M points (63-bit keys) the passes
// took 0.15-0.41 s on 2 cores, and sort_morton 0.39-0.89 s against
// 1.30-1.37 s with std::sort (docs/performance.md, twentieth round). It
// takes a second buffer of the pairs.
using Keyed = ImageData<std::pair<uint64_t, uint32_t>>;  // (see permute)
void radix_sort(Keyed& a) {
  constexpr int kBits = 11;
  constexpr size_t kBuckets = size_t(1) << kBits;
  const size_t n = a.size();
  uint64_t any = 0;
#pragma omp parallel for reduction(| : any) schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) any |= a[size_t(i)].first;
  const int top = 64 - std::countl_zero(any);
  Keyed b(n);
  std::vector<size_t> count;
  for (int shift = 0; shift < top; shift += kBits) {
    bool skip = false;
#pragma omp parallel
    {
      const size_t t = size_t(omp_get_thread_num()), nt = size_t(omp_get_num_threads());
#pragma omp single
      count.assign(nt * kBuckets, 0);
      const size_t i0 = n * t / nt, i1 = n * (t + 1) / nt;
      size_t* c = count.data() + t * kBuckets;
      for (size_t i = i0; i < i1; ++i) ++c[(a[i].first >> shift) & (kBuckets - 1)];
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
        skip = largest == n;  // every key has this digit: the order stays
      }
      if (!skip)
        for (size_t i = i0; i < i1; ++i) b[c[(a[i].first >> shift) & (kBuckets - 1)]++] = a[i];
    }
    if (!skip) a.swap(b);
  }
}

}  // namespace

std::vector<uint32_t> sort_morton(PointCloud& c) {
  const size_t n = c.size();
  if ((!c.colors.empty() && c.colors.size() != n) || (!c.intensity.empty() && c.intensity.size() != n))
    throw Error(ErrorKind::Internal, "sort_morton: " + std::to_string(n) + " positions but " +
                                         std::to_string(c.colors.size()) + " colors and " +
                                         std::to_string(c.intensity.size()) + " intensities");
  std::vector<uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  if (n < 2) return order;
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
  // One scale for all axes keeps the curve's cells cubic.
  const float ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30f});
  constexpr uint64_t kLast = (1u << 21) - 1;
  const double s = double(kLast) / double(ext);
  auto cell = [&](float v, int k) {
    const double q = double(v - lo[k]) * s;  // NaN or +-inf where v is not finite
    return q >= 0 && q < double(kLast) ? uint64_t(q) : q >= 0 || std::isnan(q) ? kLast : 0;
  };
  Keyed keys(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) {
    const Vec3f p = c.positions[size_t(i)];
    keys[size_t(i)] = {spread3(cell(p.x, 0)) | spread3(cell(p.y, 1)) << 1 | spread3(cell(p.z, 2)) << 2, uint32_t(i)};
  }
  radix_sort(keys);  // ties by index: deterministic
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) order[size_t(i)] = keys[size_t(i)].second;
  keys = {};
  permute(c.positions, order);
  permute(c.colors, order);
  permute(c.intensity, order);
  return order;
}

}  // namespace ssvis
