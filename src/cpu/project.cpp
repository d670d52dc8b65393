// Stage 1: project every point to one pixel; the nearest wins.
//
// Each pixel holds a 64-bit key (depth bits << 32 | point index) and takes
// the minimum with an atomic compare-exchange, so the winner (nearest, then
// lowest index) does not depend on the order or the thread count.
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>

#include "ssvis/timer.hpp"
#include "ssvis/stages.hpp"

namespace ssvis {

void project(const PointCloud& cloud, const Camera& camera, PointImage& out,
             ProjectStats* stats) {
  const int W = camera.width, H = camera.height;
  out.key.resize(W, H, UINT64_MAX);

  // Fold the cloud's offset into the translation (in double), then work in
  // float relative to the offset.
  const Mat4d& m = camera.world_to_camera;
  float R[9], t[3];
  for (int r = 0; r < 3; ++r) {
    double tr = m[r * 4 + 3];
    for (int c = 0; c < 3; ++c) {
      R[r * 3 + c] = float(m[r * 4 + c]);
      tr += m[r * 4 + c] * cloud.offset[c];
    }
    t[r] = float(tr);
  }
  const float fx = float(camera.fx), fy = float(camera.fy);
  const float cx = float(camera.cx), cy = float(camera.cy);
  const float near = float(camera.near);
  const float fW = float(W), fH = float(H);
  const Vec3f* pts = cloud.positions.data();
  const int64_t n = int64_t(cloud.size());
  uint64_t* keys = out.key.data.data();
  size_t culled = 0;

#pragma omp parallel for schedule(static) reduction(+ : culled)
  for (int64_t i = 0; i < n; ++i) {
    const Vec3f p = pts[i];
    const float z = R[6] * p.x + R[7] * p.y + R[8] * p.z + t[2];
    // !(z > near) also rejects NaN.
    if (!(z > near)) {
      ++culled;
      continue;
    }
    const float x = R[0] * p.x + R[1] * p.y + R[2] * p.z + t[0];
    const float y = R[3] * p.x + R[4] * p.y + R[5] * p.z + t[1];
    const float inv = 1.0f / z;
    const float u = fx * x * inv + cx, v = fy * y * inv + cy;
    if (!(u >= 0 && u < fW && v >= 0 && v < fH)) {
      ++culled;
      continue;
    }
    // u < fW in float can still round to W when cast; clamp.
    int px = int(u), py = int(v);
    px = px < W ? px : W - 1;
    py = py < H ? py : H - 1;
    const uint64_t key = (uint64_t(std::bit_cast<uint32_t>(z)) << 32) | uint64_t(uint32_t(i));
    std::atomic_ref<uint64_t> slot(keys[size_t(py) * size_t(W) + size_t(px)]);
    uint64_t cur = slot.load(std::memory_order_relaxed);
    while (key < cur && !slot.compare_exchange_weak(cur, key, std::memory_order_relaxed)) {
    }
  }

  // Resolve keys into depth, index and camera-space position.
  out.depth.resize(W, H, 0.0f);
  out.index.resize(W, H, kNoPoint);
  out.position.resize(W, H, Vec3f{});
  size_t pixels = 0;
  const int64_t npix = int64_t(W) * H;
#pragma omp parallel for schedule(static) reduction(+ : pixels)
  for (int64_t k = 0; k < npix; ++k) {
    const uint64_t key = keys[k];
    if (key == UINT64_MAX) continue;
    const uint32_t idx = uint32_t(key);
    const Vec3f p = pts[idx];
    Vec3f q;
    q.x = R[0] * p.x + R[1] * p.y + R[2] * p.z + t[0];
    q.y = R[3] * p.x + R[4] * p.y + R[5] * p.z + t[1];
    q.z = std::bit_cast<float>(uint32_t(key >> 32));
    out.depth.data[k] = q.z;
    out.index.data[k] = idx;
    out.position.data[k] = q;
    ++pixels;
  }

  if (stats) {
    stats->points_in = size_t(n);
    stats->culled = culled;
    stats->projected = size_t(n) - culled;
    stats->pixels = pixels;
  }
}

}  // namespace ssvis
