// Stage 2: the min-depth pyramid (Bouchiba, Deschaud, Goulette 2018,
// "Raw point cloud deferred shading through screen space pyramidal
// operators"): each coarser texel keeps the nearest child of its 2x2 block.
#include <limits>

#include "ssvis/stages.hpp"

namespace ssvis {

void build_depth_pyramid(const PointImage& points, int levels, DepthPyramid& out) {
  if (levels < 1) levels = 1;
  const float inf = std::numeric_limits<float>::infinity();
  out.z.resize(size_t(levels));
  out.pos.resize(size_t(levels));
  const int W = points.depth.width, H = points.depth.height;
  // Every texel is written by its loop: reshape, no clearing.
  out.z[0].reshape(W, H);
  out.pos[0].reshape(W, H);
  const int64_t n = int64_t(W) * H;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const bool has = points.index.data[i] != kNoPoint;
    out.z[0].data[i] = has ? points.depth.data[i] : inf;
    out.pos[0].data[i] = points.position.data[i];
  }
  for (int k = 1; k < levels; ++k) {
    const Image<float>& cz = out.z[k - 1];
    const Image<Vec3f>& cp = out.pos[k - 1];
    const int w = (cz.width + 1) / 2, h = (cz.height + 1) / 2;
    out.z[k].reshape(w, h);
    out.pos[k].reshape(w, h);
    Image<float>& z = out.z[k];
    Image<Vec3f>& p = out.pos[k];
#pragma omp parallel for schedule(static)
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        float best = inf;
        int bx = -1, by = -1;
        // Children in a fixed order; ties keep the first, so the result is
        // deterministic.
        for (int dy = 0; dy < 2; ++dy) {
          const int yy = 2 * y + dy;
          if (yy >= cz.height) break;
          for (int dx = 0; dx < 2; ++dx) {
            const int xx = 2 * x + dx;
            if (xx >= cz.width) break;
            const float v = cz.at(xx, yy);
            if (v < best) best = v, bx = xx, by = yy;
          }
        }
        z.at(x, y) = best;
        p.at(x, y) = bx >= 0 ? cp.at(bx, by) : Vec3f{};
      }
    }
  }
}

}  // namespace ssvis
