// Stage 1: project every point to one pixel; the nearest wins.
//
// Each pixel holds a 64-bit key (depth bits << 32 | point index); the
// smallest key wins: the nearest point, then the lowest index. Threads take
// minima in buffers of their own, merged by minimum, so the winner does not
// depend on the order or the thread count.
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include "ssvis/stages.hpp"

namespace ssvis {
ViewTransform view_transform(const PointCloud& cloud, const Camera& camera) {
  // Fold the cloud's offset into the translation (in double), then work in
  // float relative to the offset.
  ViewTransform v{};
  const Mat4d& m = camera.world_to_camera;
  for (int r = 0; r < 3; ++r) {
    double tr = m[r * 4 + 3];
    for (int c = 0; c < 3; ++c) {
      v.R[r * 3 + c] = float(m[r * 4 + c]);
      tr += m[r * 4 + c] * cloud.offset[c];
    }
    v.t[r] = float(tr);
  }
  v.fx = float(camera.fx), v.fy = float(camera.fy);
  v.cx = float(camera.cx), v.cy = float(camera.cy);
  v.near = float(camera.near);
  v.width = float(camera.width), v.height = float(camera.height);
  return v;
}

// The side planes pass through the eye: fx x + cx z >= 0 is "right of the
// left edge", and so on. Each test is linear, so testing the 8 corners
// suffices.
bool box_in_view(const std::array<float, 6>& b, const ViewTransform& v) {
  const float* R = v.R;
  const float* t = v.t;
  bool any_front = false, any_l = false, any_r = false, any_t = false, any_b = false;
  for (int c = 0; c < 8; ++c) {
    const float px = b[(c & 1) ? 3 : 0], py = b[(c & 2) ? 4 : 1], pz = b[(c & 4) ? 5 : 2];
    const float x = R[0] * px + R[1] * py + R[2] * pz + t[0];
    const float y = R[3] * px + R[4] * py + R[5] * pz + t[1];
    const float z = R[6] * px + R[7] * py + R[8] * pz + t[2];
    any_front |= z > v.near;
    any_l |= v.fx * x + v.cx * z >= 0;
    any_r |= v.fx * x + v.cx * z < v.width * z;
    any_t |= v.fy * y + v.cy * z >= 0;
    any_b |= v.fy * y + v.cy * z < v.height * z;
  }
  return any_front && any_l && any_r && any_t && any_b;
}

PointBatches make_batches(const PointCloud& cloud, size_t size) {
  PointBatches b;
  b.size = std::max<size_t>(1, size);
  const size_t n = cloud.size(), nb = (n + b.size - 1) / b.size;
  b.bounds.resize(nb);
#pragma omp parallel for schedule(static)
  for (int64_t k = 0; k < int64_t(nb); ++k) {
    const size_t i0 = size_t(k) * b.size, i1 = std::min(n, i0 + b.size);
    std::array<float, 6> bb{INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (size_t i = i0; i < i1; ++i) {
      const Vec3f p = cloud.positions[i];
      bb[0] = std::min(bb[0], p.x), bb[1] = std::min(bb[1], p.y), bb[2] = std::min(bb[2], p.z);
      bb[3] = std::max(bb[3], p.x), bb[4] = std::max(bb[4], p.y), bb[5] = std::max(bb[5], p.z);
    }
    b.bounds[size_t(k)] = bb;
  }
  return b;
}

void project(const PointCloud& cloud, const Camera& camera, PointImage& out,
             ProjectStats* stats, const PointBatches* batches) {
  const int W = camera.width, H = camera.height;

  const ViewTransform view = view_transform(cloud, camera);
  // Locals, so the loops below keep them in registers.
  float R[9], t[3];
  std::copy(view.R, view.R + 9, R);
  std::copy(view.t, view.t + 3, t);
  const float fx = view.fx, fy = view.fy, cx = view.cx, cy = view.cy, near = view.near;
  const float fW = view.width, fH = view.height;
  const Vec3f* pts = cloud.positions.data();
  const int64_t n = int64_t(cloud.size());
  size_t culled = 0;

  // Which batches may be in view, and how many are before each (a few
  // thousand box tests: serial).
  std::vector<uint8_t>& visible = out.batch_visible;
  std::vector<int64_t>& visible_before = out.batch_visible_before;
  if (batches) {
    const size_t nb = batches->bounds.size();
    visible.resize(nb);
    visible_before.resize(nb + 1);
    visible_before[0] = 0;
    for (size_t b = 0; b < nb; ++b) {
      visible[b] = box_in_view(batches->bounds[b], view);
      visible_before[b + 1] = visible_before[b] + visible[b];
    }
  }
  // Each thread keeps the nearest key per pixel in a buffer of its own
  // (plain loads and stores, no atomics); the buffers are then merged by
  // minimum, which does not depend on the order.
  const int T = std::max(1, omp_get_max_threads());
  out.thread_keys.resize(size_t(T));
#pragma omp parallel num_threads(T) reduction(+ : culled)
  {
    const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
    Image<uint64_t>& kb = tid == 0 ? out.key : out.thread_keys[size_t(tid)];
    // One slot past the image takes the culled points.
    kb.data.assign(size_t(W) * size_t(H) + 1, UINT64_MAX);
    kb.width = W, kb.height = H;
    uint64_t* keys = kb.data.data();
    // Threads take contiguous runs of batches (or of points): contiguous,
    // so that a thread's writes stay in one region of the image (the points
    // are in a coherent order), and of equal numbers of batches in view.
    const int64_t bs = batches ? int64_t(batches->size) : n;
    const int64_t nbt = batches ? int64_t(batches->bounds.size()) : 1;
    int64_t b0 = 0, b1 = 1;
    if (batches) {
      const int64_t total = visible_before.back();
      const int64_t lo = total * tid / nt, hi = total * (tid + 1) / nt;
      // First batch with at least lo (hi) visible batches before it.
      b0 = std::lower_bound(visible_before.begin(), visible_before.end(), lo) - visible_before.begin();
      b1 = tid == nt - 1 ? nbt
                         : std::lower_bound(visible_before.begin(), visible_before.end(), hi) -
                               visible_before.begin();
    }
    for (int64_t b = b0; b < b1; ++b) {
      const int64_t i0 = batches ? b * bs : n * tid / nt;
      const int64_t i1 = batches ? std::min(n, i0 + bs) : n * (tid + 1) / nt;
      if (batches && !visible[size_t(b)]) {
        culled += size_t(i1 - i0);
        continue;
      }
      // Chunks of points: a branch-free pass (vectorized) computes each
      // point's pixel, or a dummy slot past the image when it is culled, then a
      // second pass takes the minima.
      constexpr int kChunk = 512;
      uint32_t pix[kChunk];
      uint64_t kk[kChunk];
      const uint32_t dummy = uint32_t(W) * uint32_t(H);
      for (int64_t c0 = i0; c0 < i1; c0 += kChunk) {
        const int cn = int(std::min<int64_t>(kChunk, i1 - c0));
        int valid = 0;
#pragma omp simd reduction(+ : valid)
        for (int j = 0; j < cn; ++j) {
          const Vec3f p = pts[c0 + j];
          const float z = R[6] * p.x + R[7] * p.y + R[8] * p.z + t[2];
          const float x = R[0] * p.x + R[1] * p.y + R[2] * p.z + t[0];
          const float y = R[3] * p.x + R[4] * p.y + R[5] * p.z + t[1];
          const float inv = 1.0f / z;
          const float u = fx * x * inv + cx, v = fy * y * inv + cy;
          // Comparisons are false for NaN, so non-finite points are culled.
          const bool ok = (z > near) & (u >= 0.0f) & (u < fW) & (v >= 0.0f) & (v < fH);
          // u < fW in float can still round to W when cast; clamp.
          const int px = std::min(int(ok ? u : 0.0f), W - 1), py = std::min(int(ok ? v : 0.0f), H - 1);
          pix[j] = ok ? uint32_t(py) * uint32_t(W) + uint32_t(px) : dummy;
          kk[j] = (uint64_t(std::bit_cast<uint32_t>(z)) << 32) | uint64_t(uint32_t(c0 + j));
          valid += ok;
        }
        culled += size_t(cn - valid);
        for (int j = 0; j < cn; ++j) {
          uint64_t& slot = keys[pix[j]];
          slot = kk[j] < slot ? kk[j] : slot;
        }
      }
    }
#pragma omp barrier
    // Merge into out.key, each thread a band of pixels.
    if (nt > 1) {
      const int64_t np = int64_t(W) * H, k0 = np * tid / nt, k1 = np * (tid + 1) / nt;
      uint64_t* dst = out.key.data.data();
      for (int o = 1; o < nt; ++o) {
        const uint64_t* src = out.thread_keys[size_t(o)].data.data();
        for (int64_t k = k0; k < k1; ++k) dst[k] = src[k] < dst[k] ? src[k] : dst[k];
      }
    }
  }
  out.key.data.back() = UINT64_MAX;  // the culled points' slot holds no point
  const uint64_t* keys = out.key.data.data();

  // Resolve keys into depth and index. Every pixel is written, so the
  // images need no clearing.
  out.depth.reshape(W, H);
  out.index.reshape(W, H);
  size_t pixels = 0;
#pragma omp parallel for schedule(static) reduction(+ : pixels)
  for (int y = 0; y < H; ++y) {
    const size_t row = size_t(y) * size_t(W);
    for (int x = 0; x < W; ++x) {
      const uint64_t key = keys[row + size_t(x)];
      if (key == UINT64_MAX) {
        out.depth.data[row + size_t(x)] = 0.0f;
        out.index.data[row + size_t(x)] = kNoPoint;
        continue;
      }
      const float z = std::bit_cast<float>(uint32_t(key >> 32));
      out.depth.data[row + size_t(x)] = z;
      out.index.data[row + size_t(x)] = uint32_t(key);
      ++pixels;
    }
  }

  if (stats) {
    stats->points_in = size_t(n);
    stats->culled = culled;
    stats->projected = size_t(n) - culled;
    stats->pixels = pixels;
  }
}

}  // namespace ssvis
