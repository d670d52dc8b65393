// Stage 2: the min-depth pyramid (Bouchiba, Deschaud, Goulette 2018,
// "Raw point cloud deferred shading through screen space pyramidal
// operators"): each coarser texel keeps the nearest child of its 2x2 block.
#include <algorithm>
#include <limits>

#include "ssvis/stages.hpp"
#include "steal.hpp"

namespace ssvis {
namespace {

// Row y of level k's point positions, from its sources and depths
// (DepthPyramid::position_of, the same operations).
void positions_row(DepthPyramid& p, int k, int y) {
  const int w = p.src[size_t(k)].width;
  const uint32_t* s = &p.src[size_t(k)].at(0, y);
  const float* z = &p.z[size_t(k)].at(0, y);
  float* px = &p.point_x[size_t(k)].at(0, y);
  float* py = &p.point_y[size_t(k)].at(0, y);
  const float pcx = p.cx - 0.5f, pcy = p.cy - 0.5f, ifx = p.inv_fx, ify = p.inv_fy;
#pragma omp simd
  for (int x = 0; x < w; ++x) {
    px[x] = (float(s[x] & 0xffffu) - pcx) * ifx * z[x];
    py[x] = (float(s[x] >> 16) - pcy) * ify * z[x];
  }
}

// A row of level 0: the point's depth, +inf where none. A pixel holds a
// point where its depth is above 0 (PointImage::depth), so the index image
// is not read: 4 bytes a pixel, not 8. A function of its own, on pointers:
// as a lambda called in the parallel region its loop reloaded the captured
// pointers after each store and stayed scalar.
void level0_row(const float* depth, float* z, int w) {
  const float inf = std::numeric_limits<float>::infinity();
#pragma omp simd
  for (int x = 0; x < w; ++x) z[x] = depth[x] > 0.0f ? depth[x] : inf;
}
}  // namespace

void DepthPyramid::derive_positions() {
  point_x.resize(src.size());
  point_y.resize(src.size());
  for (size_t k = 0; k < src.size(); ++k) {
    point_x[k].reshape(src[k].width, src[k].height);  // level 0: empty, as src[0]
    point_y[k].reshape(src[k].width, src[k].height);
    for (int y = 0; y < src[k].height; ++y) positions_row(*this, int(k), y);
  }
}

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
  // Every texel is written by its loop: reshape, no clearing. Level 0 has
  // no stored sources: each pixel's is its own coordinates.
  out.z[0].reshape(W, H);
  out.src[0] = Image<uint32_t>();
  out.point_x.resize(size_t(levels));
  out.point_y.resize(size_t(levels));
  out.point_x[0] = Image<float>();
  out.point_y[0] = Image<float>();
  // Level 0's row y (level0_row) is written by level 1's rows, each just
  // before it reads its two (one pass over the image, the rows still in the
  // cache), or alone when there is no level 1.
  auto level0 = [&](int y) { level0_row(&points.depth.at(0, y), &out.z[0].at(0, y), W); };
  // Rows no unit of the projection reaches hold no point (row_empty): the
  // texels of level k's row y lie over level-0 rows y 2^k .. (y + 1) 2^k - 1,
  // and where none of those is reached they are +inf with their block's
  // first child's source, (y 2^k, x 2^k), as the loops below would give;
  // written without reading the rows below. Around a scan, most rows.
  std::vector<int>& before = out.reached_before;
  before.resize(size_t(H) + 1);
  before[0] = 0;
  for (int y = 0; y < H; ++y) before[size_t(y) + 1] = before[size_t(y)] + !points.row_empty(y);
  // v 2^k for any level k (a pyramid may have more levels than the image
  // has bits; v < 2^31): past any row or column where it does not fit.
  auto times_pow2 = [](int64_t v, int k) { return v == 0 ? int64_t(0) : k >= 32 ? INT64_MAX : v << k; };
  auto unreached = [&](int k, int y) {
    return before[size_t(std::min<int64_t>(H, times_pow2(y + 1, k)))] ==
           before[size_t(std::min<int64_t>(H, times_pow2(y, k)))];
  };
  auto empty_row = [&](int k, int y) {
    Image<float>& z = out.z[size_t(k)];
    std::fill(&z.at(0, y), &z.at(0, y) + z.width, inf);
    if (k == 0) return;
    uint32_t* so = &out.src[size_t(k)].at(0, y);
    // (A texel's first child lies in the image: y 2^k < H, x 2^k < W.)
    const uint32_t row = uint32_t(times_pow2(y, k)) << 16;
    const int shift = std::min(k, 31);  // x = 0 alone where k >= 31
#pragma omp simd
    for (int x = 0; x < z.width; ++x) so[x] = row | (uint32_t(x) << shift);
    positions_row(out, k, y);
  };
  if (levels == 1) {
    StealSegments steal(H, kStealRows);
#pragma omp parallel num_threads(steal.threads())
    for (StealRange r(steal); r.next();)
      for (int y = int(r.begin); y < int(r.end); ++y) unreached(0, y) ? empty_row(0, y) : level0(y);
    return;
  }
  for (int k = 1; k < levels; ++k) {
    const int w = (out.z[size_t(k - 1)].width + 1) / 2, h = (out.z[size_t(k - 1)].height + 1) / 2;
    out.z[size_t(k)].reshape(w, h);
    out.src[size_t(k)].reshape(w, h);
    out.point_x[size_t(k)].reshape(w, h);
    out.point_y[size_t(k)].reshape(w, h);
  }
  // Row y of level k >= 1, from level k - 1's rows 2y and 2y + 1.
  auto level_row = [&](int k, int y) {
    const Image<float>& cz = out.z[size_t(k - 1)];
    const Image<uint32_t>& cs = out.src[size_t(k - 1)];
    const bool from_pixels = k == 1;  // level 0's sources are the pixels
    auto source = [&](int xx, int yy) {
      return from_pixels ? uint32_t(yy) << 16 | uint32_t(xx) : cs.at(xx, yy);
    };
    const int w = out.z[size_t(k)].width;
    Image<float>& z = out.z[size_t(k)];
    Image<uint32_t>& sr = out.src[size_t(k)];
    if (unreached(k, y)) {
      if (from_pixels)
        for (int yy = 2 * y; yy < std::min(2 * y + 2, H); ++yy) empty_row(0, yy);
      empty_row(k, y);
      return;
    }
    if (from_pixels)
      for (int yy = 2 * y; yy < std::min(2 * y + 2, H); ++yy) level0(yy);
    // Blocks with all four children inside: the same choice without
    // branches (a strictly nearer later child replaces the earlier one).
    const int full_w = 2 * y + 1 < cz.height ? cz.width / 2 : 0;
    if (full_w > 0) {
      const float* z0 = &cz.at(0, 2 * y);
      const float* z1 = &cz.at(0, 2 * y + 1);
      float* zo = &z.at(0, y);
      uint32_t* so = &sr.at(0, y);
      // The nearest of the block's four children (in x, then y order),
      // into zo[x]; returns the source of that child among the four given.
      // The sources are given and picked by selects: with the child's
      // index picked first and its source loaded from it (or the loads
      // under the selects), GCC left the loop of levels 2 and up scalar
      // and branchy, mispredicted on the depths' order (28% of the
      // pyramid's samples, for a third as many texels as level 1's).
      // Whole frames alternating in one process: the pyramid 0.55 ->
      // 0.37 ms, the frame 8.45 -> 8.21.
      auto pick = [&](int x, uint32_t sa, uint32_t sb, uint32_t sc, uint32_t sd) {
        float m = z0[2 * x];
        uint32_t from = sa;
        const float b = z0[2 * x + 1], c = z1[2 * x], d = z1[2 * x + 1];
        from = b < m ? sb : from, m = b < m ? b : m;
        from = c < m ? sc : from, m = c < m ? c : m;
        from = d < m ? sd : from, m = d < m ? d : m;
        zo[x] = m;
        return from;
      };
      if (from_pixels) {
        const uint32_t row = uint32_t(2 * y) << 16, next = row + (1u << 16);
#pragma omp simd
        for (int x = 0; x < full_w; ++x) {
          const uint32_t c0 = uint32_t(2 * x), c1 = c0 + 1;
          so[x] = pick(x, row | c0, row | c1, next | c0, next | c1);
        }
      } else {
        const uint32_t* s0 = &cs.at(0, 2 * y);
        const uint32_t* s1 = &cs.at(0, 2 * y + 1);
#pragma omp simd
        for (int x = 0; x < full_w; ++x) so[x] = pick(x, s0[2 * x], s0[2 * x + 1], s1[2 * x], s1[2 * x + 1]);
      }
    }
    for (int x = full_w; x < w; ++x) {
      float best = inf;
      uint32_t from = source(2 * x, 2 * y);
      // Children in a fixed order; ties keep the first, so the result is
      // deterministic.
      for (int dy = 0; dy < 2; ++dy) {
        const int yy = 2 * y + dy;
        if (yy >= cz.height) break;
        for (int dx = 0; dx < 2; ++dx) {
          const int xx = 2 * x + dx;
          if (xx >= cz.width) break;
          const float v = cz.at(xx, yy);
          if (v < best) best = v, from = source(xx, yy);
        }
      }
      z.at(x, y) = best;
      sr.at(x, y) = from;
    }
    positions_row(out, k, y);
  };
  // One parallel region for all levels: level 1's rows (and level 0's under
  // them) taken as the threads get to them (StealSegments), each level above
  // in even shares after a barrier (a level reads the one below; level 2 is
  // a sixteenth of the image, the next ones a few thousand texels or fewer,
  // less work than a region of their own cost).
  StealSegments steal(out.z[1].height, kStealRows);
#pragma omp parallel num_threads(steal.threads())
  {
    for (StealRange r(steal); r.next();)
      for (int y = int(r.begin); y < int(r.end); ++y) level_row(1, y);
    for (int k = 2; k < levels; ++k) {
#pragma omp barrier
#pragma omp for schedule(static) nowait
      for (int y = 0; y < out.z[size_t(k)].height; ++y) level_row(k, y);
    }
  }
}

}  // namespace ssvis
