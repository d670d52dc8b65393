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
  // Every texel is written by its loop: reshape, no clearing.
  out.z[0].reshape(W, H);
  out.src[0].reshape(W, H);
#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t i = size_t(y) * size_t(W) + size_t(x);
      out.z[0].data[i] = points.index.data[i] != kNoPoint ? points.depth.data[i] : inf;
      out.src[0].data[i] = uint32_t(y) << 16 | uint32_t(x);
    }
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
      for (int x = 0; x < w; ++x) {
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
