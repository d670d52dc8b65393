#include "ssvis/cloud.hpp"

#include <algorithm>
#include <numeric>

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

template <class T>
void permute(std::vector<T>& v, const std::vector<uint32_t>& order) {
  if (v.empty()) return;
  std::vector<T> out(v.size());
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(order.size()); ++i) out[size_t(i)] = v[order[size_t(i)]];
  v.swap(out);
}

}  // namespace

std::vector<uint32_t> sort_morton(PointCloud& c) {
  const size_t n = c.size();
  std::vector<uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  if (n < 2) return order;
  float lo[3] = {c.positions[0].x, c.positions[0].y, c.positions[0].z}, hi[3] = {lo[0], lo[1], lo[2]};
  for (const Vec3f& p : c.positions) {
    lo[0] = std::min(lo[0], p.x), hi[0] = std::max(hi[0], p.x);
    lo[1] = std::min(lo[1], p.y), hi[1] = std::max(hi[1], p.y);
    lo[2] = std::min(lo[2], p.z), hi[2] = std::max(hi[2], p.z);
  }
  // One scale for all axes keeps the curve's cells cubic.
  const float ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30f});
  const double s = double((1u << 21) - 1) / double(ext);
  std::vector<std::pair<uint64_t, uint32_t>> keys(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) {
    const Vec3f p = c.positions[size_t(i)];
    const uint64_t x = uint64_t(double(p.x - lo[0]) * s), y = uint64_t(double(p.y - lo[1]) * s),
                   z = uint64_t(double(p.z - lo[2]) * s);
    keys[size_t(i)] = {spread3(x) | spread3(y) << 1 | spread3(z) << 2, uint32_t(i)};
  }
  std::sort(keys.begin(), keys.end());  // ties by index: deterministic
  for (size_t i = 0; i < n; ++i) order[i] = keys[i].second;
  keys = {};
  permute(c.positions, order);
  permute(c.colors, order);
  permute(c.intensity, order);
  return order;
}

}  // namespace ssvis
