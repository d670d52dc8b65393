// Stage 3: the neighbourhood level map, one per rule.
//  - fixed: Pintus, Gobbetti, Agus 2011, "Real-time rendering of massive
//    unstructured raw point clouds using screen-space operators".
//  - depth: Bouchiba, Deschaud, Goulette 2018, L = p / z.
//  - density: Morishima & Ogawa, "A Study on Occlusion Estimation for Fast and
//    High-Quality Rendering of 3D Point Clouds Considering Density" (IPSJ SIG
//    Technical Report), L = p' / sqrt(sigma), 3x3 median over the levels.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"
#include "steal.hpp"
#include "lanes.hpp"

namespace ssvis {

namespace {

// 3 x 2^(j - 1/2): the side at which round(log2(side / 3)) reaches j.
double side_bound(int j) { return 3.0 * std::exp2(double(j) - 0.5); }

// The largest positive float x with pred(x) true, for a predicate that is
// true up to some x and false beyond (positive floats order like their
// bits); 0 when it holds for none.
template <class Pred>
float largest_float(Pred pred) {
  uint32_t lo = 0, hi = 0x7f800000u;  // +0 .. +inf
  if (pred(std::bit_cast<float>(hi))) return std::bit_cast<float>(hi);
  if (!pred(std::bit_cast<float>(1u))) return 0.0f;
  lo = 1;  // pred(lo) true, pred(hi) false
  while (hi - lo > 1) {
    const uint32_t mid = lo + (hi - lo) / 2;
    (pred(std::bit_cast<float>(mid)) ? lo : hi) = mid;
  }
  return std::bit_cast<float>(lo);
}

// The density grid's cells at 8 lanes (at8) and 16 (at16).
#define SSVIS_KERNELS "density_cells.inl"
#include "at_each_width.inl"

}  // namespace

namespace {
// Each pixel with a point (level 0 finite) takes its cell's level, 0
// elsewhere: cell by cell along each row (no division per pixel); every
// pixel of `level` is written.
void expand_levels(const Image<uint8_t>& cells, int c, const Image<float>& z0, Image<uint8_t>& level) {
  const int W = z0.width, H = z0.height, gw = cells.width;
  level.reshape(W, H);
  StealSegments steal(H, kStealRows);
#pragma omp parallel num_threads(steal.threads())
  for (StealRange r(steal); r.next();)
    for (int y = int(r.begin); y < int(r.end); ++y) {
      const uint8_t* row = &cells.at(0, y / c);
      const float* z = &z0.at(0, y);
      uint8_t* out = &level.at(0, y);
      for (int cx = 0; cx < gw; ++cx) {
        const uint8_t l = row[cx];
        const int x0 = cx * c, x1 = std::min(W, x0 + c);
        for (int x = x0; x < x1; ++x) out[x] = z[x] < INFINITY ? l : uint8_t(0);
      }
    }
}
}  // namespace

Image<uint8_t> per_pixel_levels(const LevelMap& levels, const DepthPyramid& pyramid) {
  if (levels.cell <= 0) return levels.level;
  Image<uint8_t> out;
  expand_levels(levels.cells, levels.cell, pyramid.z[0], out);
  return out;
}

int level_from_side(double side_px, int max_level) {
  int l = 0;
  while (l < max_level && side_px >= side_bound(l + 1)) ++l;  // false for NaN
  return l;
}

std::array<float, kMaxLevels> depth_level_bounds(double p, int max_level) {
  std::array<float, kMaxLevels> b{};
  for (int j = 1; j <= std::min(max_level, kMaxLevels); ++j)
    b[size_t(j - 1)] = largest_float([&](float z) { return p / double(z) >= side_bound(j); });
  return b;
}

std::array<float, kMaxLevels> density_level_bounds(double p, int max_level) {
  std::array<float, kMaxLevels> b{};
  for (int j = 1; j <= std::min(max_level, kMaxLevels); ++j)
    b[size_t(j - 1)] =
        largest_float([&](float s) { return p / std::sqrt(double(s)) >= side_bound(j); });
  return b;
}

void level_map_fixed(const PointImage& points, int level, LevelMap& out) {
  // In the per-cell form, cells of 16 (the occlusion test reads a group's
  // level from its cell): a byte a cell, not a pass over the pixels.
  const int W = points.depth.width, H = points.depth.height, c = 16;
  out.cell = c;
  out.level.reshape(0, 0);  // (its storage kept for a per-pixel map later)
  out.cells.reshape((W + c - 1) / c, (H + c - 1) / c);
  std::fill(out.cells.data.begin(), out.cells.data.end(), uint8_t(std::clamp(level, 0, 255)));
}

void level_map_depth(const PointImage& points, const DepthPyramid& pyramid, double p,
                     int max_level, LevelMap& out) {
  const int W = points.depth.width, H = points.depth.height;
  const int k = std::min(3, pyramid.levels() - 1);
  if (k < 0 || pyramid.z[size_t(k)].width != ((W - 1) >> k) + 1 ||
      pyramid.z[size_t(k)].height != ((H - 1) >> k) + 1)
    fail_usage("level_map_depth: the depth pyramid is not the point image's");
  const Image<float>& zs = pyramid.z[size_t(k)];
  // In the per-cell form: a cell is a texel of level k (2^k pixels a side),
  // whose level the rule gives from its depth, the nearest of its block;
  // a byte a texel, not a pass over the pixels.
  out.cell = 1 << k;
  out.level.reshape(0, 0);  // (its storage kept for a per-pixel map later)
  out.cells.reshape(zs.width, zs.height);
  // level_from_side(p / z) as comparisons with the bounds (no log per
  // texel); an empty block (+inf) takes 0, and none of its pixels is tested.
  const std::array<float, kMaxLevels> bound = depth_level_bounds(p, max_level);
  const int nl = std::min(max_level, kMaxLevels);
  const float* z = zs.data.data();
  uint8_t* cells = out.cells.data.data();
  const int64_t n = int64_t(zs.size());
#pragma omp parallel for schedule(static) if (n >= (int64_t(1) << 18))
  for (int64_t i = 0; i < n; ++i) {
    int l = 0;
    for (int j = 0; j < nl; ++j) l += z[i] <= bound[size_t(j)];
    cells[i] = uint8_t(l);
  }
}

void median_filter_levels(const Image<int8_t>& in, Image<int8_t>& out) {
  const int W = in.width, H = in.height;
  out.reshape(W, H);  // every cell written below
  int top = 0;  // the largest level
  for (const int8_t v : in.data) top = std::max(top, int(v));
  // Without branches on the levels (a sort of the 9 values ran at 24 ns a
  // cell, mispredicted): in runs of up to 64 cells of a row, the count n of
  // the 3 x 3 cells that have a level, then for each t below the largest
  // level the count of those at or below t. The median (the lower middle,
  // index (n - 1) / 2 of the sorted levels) is the number of t whose count
  // is at most (n - 1) / 2, as the counts only grow with t. Rows in
  // parallel (serial, the other thread waited for it).
  StealSegments steal(H, 4);
#pragma omp parallel num_threads(steal.threads())
  for (StealRange r(steal); r.next();)
    for (int y = int(r.begin); y < int(r.end); ++y)
      for (int x0 = 0; x0 < W; x0 += 64) {
        const int n = std::min(64, W - x0);
        int8_t v[9][64];  // the 3 x 3 cells' levels, -1 outside the grid
        for (int k = 0; k < 9; ++k) {
          const int yy = y + k / 3 - 1, dx = k % 3 - 1;
          // Cells i in [lo, hi) lie inside the grid.
          const int lo = yy < 0 || yy >= H ? n : std::max(0, -(x0 + dx)), hi = std::max(lo, std::min(n, W - x0 - dx));
          for (int i = 0; i < lo; ++i) v[k][i] = -1;
          if (lo < hi) std::memcpy(&v[k][lo], &in.at(x0 + lo + dx, yy), size_t(hi - lo));
          for (int i = hi; i < n; ++i) v[k][i] = -1;
        }
        int8_t half[64], median[64];
        for (int i = 0; i < n; ++i) {
          int c = 0;
          for (int k = 0; k < 9; ++k) c += v[k][i] >= 0;
          half[i] = int8_t((c - 1) / 2);  // c >= 1 where the cell has a level
          median[i] = 0;
        }
        for (int t = 0; t < top; ++t)
          for (int i = 0; i < n; ++i) {
            int c = 0;
            for (int k = 0; k < 9; ++k) c += (v[k][i] >= 0) & (v[k][i] <= t);
            median[i] = int8_t(median[i] + (c <= half[i]));
          }
        for (int i = 0; i < n; ++i) out.at(x0 + i, y) = v[4][i] < 0 ? int8_t(-1) : median[i];
      }
}

void level_map_density(const DepthPyramid& pyramid, const DensityOptions& o, DensityGrid& g,
                       LevelMap& out) {
  const Image<float>& z0 = pyramid.z[0];  // +inf where no point
  const int W = z0.width, H = z0.height;
  const int c = std::max(1, o.cell);
  const int gw = (W + c - 1) / c, gh = (H + c - 1) / c;
  const float inf = std::numeric_limits<float>::infinity();
  g.cell = c;
  g.zmin.resize(gw, gh, inf);
  g.front_count.resize(gw, gh, 0);
  g.sigma.resize(gw, gh, 0.0f);
  g.raw_level.resize(gw, gh, -1);
  const float e_fixed = float(o.e);
  const bool relative = o.e_cells > 0 && o.focal > 0;
  const float e_scale = relative ? float(o.e_cells * c / o.focal) : 0.0f;
#if SSVIS_WIDE
  const bool wide = wide_simd();  // each cell's statistics 16 columns at a time (else 8)
#endif
  // Where the cell is 2^j pixels (the default 16: j = 4), level j of the
  // pyramid holds each cell's nearest depth (the minimum of its pixels', the
  // same float): the cells with no point are skipped and the others need
  // only the pass that counts their front points.
  const Image<float>* zc = nullptr;
  for (int j = 1; j < pyramid.levels(); ++j)
    if ((1 << j) == c && pyramid.z[size_t(j)].width == gw && pyramid.z[size_t(j)].height == gh)
      zc = &pyramid.z[size_t(j)];

  {
    StealSegments steal(gh, 1);
#pragma omp parallel num_threads(steal.threads())
    for (StealRange r(steal); r.next();)
      for (int cy = int(r.begin); cy < int(r.end); ++cy) {
        const int y0 = cy * c, y1 = std::min(H, y0 + c);
        // A cell with a point: its nearest depth and count of front points.
        auto done = [&](int cx, float zmin, uint32_t count) {
          const int x0 = cx * c, x1 = std::min(W, x0 + c);
          const float sigma = float(count) / float((x1 - x0) * (y1 - y0));
          g.zmin.at(cx, cy) = zmin;
          g.front_count.at(cx, cy) = count;
          g.sigma.at(cx, cy) = sigma;
          // count >= 1 (the nearest point itself), so sigma > 0.
          g.raw_level.at(cx, cy) = int8_t(level_from_side(o.p / std::sqrt(double(sigma)), o.max_level));
        };
#if SSVIS_WIDE
        if (wide) {
          at16::cell_row(z0, zc, c, cy, relative, e_scale, e_fixed, done);
          continue;
        }
#endif
#if defined(__AVX2__)
        at8::cell_row(z0, zc, c, cy, relative, e_scale, e_fixed, done);
#else
        for (int cx = 0; cx < gw; ++cx) {
          const int x0 = cx * c, x1 = std::min(W, x0 + c);
          // Branch-free rows (empty pixels are +inf), so they vectorize.
          float zmin = inf;
          if (zc) {
            zmin = zc->at(cx, cy);
          } else {
            for (int y = y0; y < y1; ++y) {
              const float* z = &z0.at(0, y);
              for (int x = x0; x < x1; ++x) zmin = z[x] < zmin ? z[x] : zmin;
            }
          }
          if (zmin == inf) continue;  // empty cell: no level
          const float e = relative ? e_scale * zmin : e_fixed;
          uint32_t count = 0;
          for (int y = y0; y < y1; ++y) {
            const float* z = &z0.at(0, y);
            for (int x = x0; x < x1; ++x) count += z[x] - zmin < e;  // false for +inf
          }
          done(cx, zmin, count);
        }
#endif
      }
  }
  if (o.median)
    median_filter_levels(g.raw_level, g.cell_level);
  else
    g.cell_level = g.raw_level;

  // The cells' levels, 0 for a cell without one (its pixels have no point).
  out.cells.reshape(gw, gh);
  for (size_t i = 0; i < out.cells.size(); ++i)
    out.cells.data[i] = uint8_t(std::max<int8_t>(0, g.cell_level.data[i]));
  if (!o.per_pixel) {
    // The per-cell form. Without the per-pixel pass (a read of level 0 and
    // a write of every pixel's level: 0.17 of the stage's 0.46 ms a frame on
    // the bench path), the occlusion test reads the cells (see
    // estimate_occlusion): whole frames alternating in one process, the
    // levels 0.51 -> 0.29 ms, the frame 10.53 -> 10.25 (a slow minute).
    out.cell = c;
    out.level.reshape(0, 0);
    return;
  }
  out.cell = 0;
  expand_levels(out.cells, c, z0, out.level);
}

}  // namespace ssvis
