// Stage 2: the min-depth pyramid (Bouchiba, Deschaud, Goulette 2018,
// "Raw point cloud deferred shading through screen space pyramidal
// operators"): each coarser texel keeps the nearest child of its 2x2 block.
#include <limits>

#include "ssvis/stages.hpp"

namespace ssvis {

void build_depth_pyramid(const PointImage& points, const Camera& camera, int levels,
                         DepthPyramid& out) {
  if (levels < 1) levels = 1;
  const float inf = std::numeric_limits<float>::infinity();
  out.z.resize(size_t(levels));
  out.src.resize(size_t(levels));
  out.cx = float(camera.cx);
  out.cy = float(camera.cy);
  out.inv_fx = float(1.0 / camera.fx);
  out.inv_fy = float(1.0 / camera.fy);
  const int W = points.depth.width, H = points.depth.height;
  // Every texel is written by its loop: reshape, no clearing. Level 0's
  // sources are each pixel's own coordinates: written when the size changes.
  out.z[0].reshape(W, H);
  const bool fill_src = out.src[0].width != W || out.src[0].height != H || out.src0_filled != 1;
  out.src[0].reshape(W, H);
#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y) {
    const uint32_t* index = &points.index.at(0, y);
    const float* depth = &points.depth.at(0, y);
    float* z = &out.z[0].at(0, y);
    for (int x = 0; x < W; ++x) z[x] = index[x] != kNoPoint ? depth[x] : inf;
    if (fill_src) {
      uint32_t* src = &out.src[0].at(0, y);
      for (int x = 0; x < W; ++x) src[x] = uint32_t(y) << 16 | uint32_t(x);
    }
  }
  out.src0_filled = 1;
  for (int k = 1; k < levels; ++k) {
    const Image<float>& cz = out.z[size_t(k - 1)];
    const Image<uint32_t>& cs = out.src[size_t(k - 1)];
    const int w = (cz.width + 1) / 2, h = (cz.height + 1) / 2;
    out.z[size_t(k)].reshape(w, h);
    out.src[size_t(k)].reshape(w, h);
    Image<float>& z = out.z[size_t(k)];
    Image<uint32_t>& sr = out.src[size_t(k)];
#pragma omp parallel for schedule(static)
    for (int y = 0; y < h; ++y) {
      // Blocks with all four children inside: the same choice without
      // branches (a strictly nearer later child replaces the earlier one).
      const int full_w = 2 * y + 1 < cz.height ? cz.width / 2 : 0;
      if (full_w > 0) {
        const float* z0 = &cz.at(0, 2 * y);
        const float* z1 = &cz.at(0, 2 * y + 1);
        const uint32_t* s0 = &cs.at(0, 2 * y);
        const uint32_t* s1 = &cs.at(0, 2 * y + 1);
        float* zo = &z.at(0, y);
        uint32_t* so = &sr.at(0, y);
#pragma omp simd
        for (int x = 0; x < full_w; ++x) {
          float m = z0[2 * x];
          uint32_t f = s0[2 * x];
          const float b = z0[2 * x + 1], c = z1[2 * x], d = z1[2 * x + 1];
          f = b < m ? s0[2 * x + 1] : f, m = b < m ? b : m;
          f = c < m ? s1[2 * x] : f, m = c < m ? c : m;
          f = d < m ? s1[2 * x + 1] : f, m = d < m ? d : m;
          zo[x] = m;
          so[x] = f;
        }
      }
      for (int x = full_w; x < w; ++x) {
        float best = inf;
        uint32_t from = cs.at(2 * x, 2 * y);
        // Children in a fixed order; ties keep the first, so the result is
        // deterministic.
        for (int dy = 0; dy < 2; ++dy) {
          const int yy = 2 * y + dy;
          if (yy >= cz.height) break;
          for (int dx = 0; dx < 2; ++dx) {
            const int xx = 2 * x + dx;
            if (xx >= cz.width) break;
            const float v = cz.at(xx, yy);
            if (v < best) best = v, from = cs.at(xx, yy);
          }
        }
        z.at(x, y) = best;
        sr.at(x, y) = from;
      }
    }
  }
}

}  // namespace ssvis
