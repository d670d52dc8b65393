// Stage 4: the pyramidal 8-sector occlusion test (Bouchiba, Deschaud,
// Goulette 2018, after the horizon-based visibility of Pintus, Gobbetti,
// Agus 2011). See stages.hpp for the exact rule.
#include <omp.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>

#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"
#include "steal.hpp"
#include "lanes.hpp"

namespace ssvis {
namespace {

constexpr int kDx[8] = {-1, 0, 1, 1, 1, 0, -1, -1};
constexpr int kDy[8] = {-1, -1, -1, 0, 1, 1, 1, 0};

// The test's inputs, with the camera's constants, passed to the per-pixel
// and per-group tests below (inlined, so the loops keep them in registers).
struct Test {
  const DepthPyramid& pyr;
  const Image<float>& z0;
  int top;  // the pyramid's top level
  float thr8;  // threshold x 8: the sectors' sum is compared with it
  // Positions are rebuilt from a texel's source pixel and depth (see
  // DepthPyramid::position_of).
  float pcx, pcy, ifx, ify;
  // Whether the row kernels may trust their estimates (occlusion_row.inl);
  // false: every tested pixel is tested one by one.
  bool estimates = true;
  // (float(c) - pcx) * ifx for columns c from -1 to W + 16 (colx[c]), as
  // position_of computes it: the row kernels' level-0 points take their x
  // from it (OcclusionMask::columns).
  const float* colx = nullptr;
};

// Whether every neighbour's |d|^2 lies in [2^-124, 2^124] (occlusion_row.inl)
// when the tested points' depths lie in [zlo, zhi]. p is a tested pixel's
// point, q a cell's: another pixel's, both ((c - pcx) ifx z, (r - pcy) ify
// z, z) for their column c, row r and depth z. From below: where their
// depths differ, |d.z| is at least zlo 2^-24 (two floats >= zlo differ by
// an ulp or more); where they are equal, they lie in other columns or rows,
// and with |pcx|, |pcy| <= 2^20 (c, r < 2^14) the rounded (c - pcx) ifx of
// two columns differ by at least 0.7 ifx, so |d.x| >= 0.5 ifx z (or |d.y|
// >= 0.5 ify z). From above: |p| and |q| are at most z (1 + (|pcx| + W)
// |ifx| + (|pcy| + H) |ify|), and |d| at most their sum. False where no
// bound holds (an absurd scale or principal point): the pixels are then
// tested one by one, at the same verdicts.
bool estimates_hold(const Test& t, float zlo, float zhi) {
  if (!(zlo <= zhi)) return true;  // nothing tested
  const double ifx = std::abs(double(t.ifx)), ify = std::abs(double(t.ify));
  const double pcx = std::abs(double(t.pcx)), pcy = std::abs(double(t.pcy));
  if (!(pcx <= 0x1p20 && pcy <= 0x1p20)) return false;
  const double spread = 1 + (pcx + t.z0.width) * ifx + (pcy + t.z0.height) * ify;
  return double(zlo) >= 0x1p-38 && std::min(ifx, ify) * double(zlo) >= 0x1p-61 &&
         2.02 * double(zhi) * spread <= 0x1p62;
}

// Whether the point at pixel (x, y) (not background) is occluded: the rule
// of stages.hpp one pixel at a time, its 8 sectors in one vector where all 8
// cells lie inside the level. The portable build's test (the AVX2 and
// AVX-512 builds test every pixel in the row kernels, edges included).
// `level`: the pixel's (LevelMap).
[[gnu::always_inline]] inline bool occluded_at(const Test& t, int x, int y, int level) {
  const DepthPyramid& pyr = t.pyr;
  const float pcx = t.pcx, pcy = t.pcy, ifx = t.ifx, ify = t.ify;
  const size_t i = size_t(y) * size_t(t.z0.width) + size_t(x);
  // Level 0's source is the pixel itself (y << 16 | x).
  const Vec3f p = pyr.position_of(uint32_t(y) << 16 | uint32_t(x), t.z0.data[i]);
  const float il = 1.0f / std::sqrt(p.x * p.x + p.y * p.y + p.z * p.z);
  const float ex = -p.x * il, ey = -p.y * il, ez = -p.z * il;  // toward the eye
  alignas(32) float sector[8] = {1, 1, 1, 1, 1, 1, 1, 1};  // a vector register
  const int l = std::min(level, t.top);
  for (int k = 0; k <= l; ++k) {
    const Image<float>& zk = pyr.z[size_t(k)];
    const Image<uint32_t>& sk = pyr.src[size_t(k)];
    const int cx = x >> k, cy = y >> k, w = zk.width;
    if (cx >= 1 && cy >= 1 && cx + 1 < w && cy + 1 < zk.height) {
      // All 8 cells inside: a branch-free pass over the sectors, which
      // the compiler vectorizes.
      const float* zp = zk.data.data() + size_t(cy) * size_t(w) + size_t(cx);
      alignas(32) float open[8];
      auto openness = [&](auto source) {
#pragma omp simd
        for (int s = 0; s < 8; ++s) {
          const int o = kDy[s] * w + kDx[s];
          const uint32_t sq = source(s, o);
          const float zq = zp[o];
          const float dx = (float(int32_t(sq & 0xffffu)) - pcx) * ifx * zq - p.x;
          const float dy = (float(int32_t(sq >> 16)) - pcy) * ify * zq - p.y;
          const float dz = zq - p.z;
          const float d2 = dx * dx + dy * dy + dz * dz;
          const float op = 1.0f - (dx * ex + dy * ey + dz * ez) / std::sqrt(d2);
          // An empty cell (+inf) or the same point (d2 = 0) leaves it open.
          open[s] = ((zq < INFINITY) & (d2 > 0)) ? op : 1.0f;
        }
      };
      if (k == 0) {  // level 0 stores no sources: a texel's is itself
        const uint32_t c0 = uint32_t(cy) << 16 | uint32_t(cx);
        openness([&](int s, int) { return c0 + (uint32_t(kDy[s]) << 16) + uint32_t(kDx[s]); });
      } else {
        const uint32_t* sp = sk.data.data() + size_t(cy) * size_t(w) + size_t(cx);
        openness([&](int, int o) { return sp[o]; });
      }
#pragma omp simd
      for (int s = 0; s < 8; ++s) sector[s] = open[s] < sector[s] ? open[s] : sector[s];
      continue;
    }
    for (int s = 0; s < 8; ++s) {
      const int nx = cx + kDx[s], ny = cy + kDy[s];
      if (nx < 0 || ny < 0 || nx >= zk.width || ny >= zk.height) continue;
      const size_t j = size_t(ny) * size_t(zk.width) + size_t(nx);
      if (!(zk.data[j] < INFINITY)) continue;
      const Vec3f q = pyr.position_of(k == 0 ? uint32_t(ny) << 16 | uint32_t(nx) : sk.data[j], zk.data[j]);
      const float dx = q.x - p.x, dy = q.y - p.y, dz = q.z - p.z;
      const float d2 = dx * dx + dy * dy + dz * dz;
      if (!(d2 > 0)) continue;  // the same point: no direction
      const float open = 1.0f - (dx * ex + dy * ey + dz * ez) / std::sqrt(d2);
      sector[s] = std::min(sector[s], open);
    }
  }
  float sum = 0;
  for (float v : sector) sum += v;
  return sum < t.thr8;
}

// A row's levels (LevelMap): its cells' (per-cell form), and where each
// cell spans whole groups of 16 pixels, `whole` is the cell's side;
// otherwise `pixels` has each pixel's.
struct RowLevels {
  const uint8_t* cells;
  int whole;
  const uint8_t* pixels;
  // Pixel x's level.
  uint8_t at(int x) const { return whole ? cells[x / whole] : pixels[x]; }
};

// The per-pixel test of pixel (x, y) of a row with levels `lv`, out of
// line: the row kernels' second test of the lanes near the threshold
// (occlusion_row.inl), 2 to 6 groups in ten thousand. (Inlined there,
// BM_Occlusion/2 took 2.40-2.55 ms, out of line 2.33-2.51.)
[[gnu::noinline, maybe_unused]] bool occluded_again(const Test& t, int x, int y, const RowLevels& lv) {
  return occluded_at(t, x, y, lv.at(x));
}

// Tests pixel (x, y) (not background) and writes its code (branch-free:
// whether a point is occluded is hard to predict) and counts.
[[gnu::always_inline]] inline void test_pixel(const Test& t, int x, int y, int level, uint8_t& code,
                                              size_t& removed, size_t& kept) {
  const bool occluded = occluded_at(t, x, y, level);
  code = occluded ? kMaskRemoved : kMaskKept;
  removed += size_t(occluded);
  kept += size_t(!occluded);
}

// The most pyramid levels the test reads (the row kernels keep a table of
// them): 2^31 pixels halve to one in 32 levels.
constexpr int kMostPyramidLevels = 32;

// The row kernel at 8 lanes (at8) and 16 (at16).
#define SSVIS_KERNELS "occlusion_row.inl"
#include "at_each_width.inl"

}  // namespace

void estimate_occlusion(const DepthPyramid& pyr, const LevelMap& levels, double threshold,
                        OcclusionMask& out) {
  if (pyr.levels() < 1 || pyr.levels() > kMostPyramidLevels)
    fail_usage("estimate_occlusion: the depth pyramid has " + std::to_string(pyr.levels()) + " levels (1.." +
               std::to_string(kMostPyramidLevels) + " are tested)");
  const Image<float>& z0 = pyr.z[0];
  const int W = z0.width, H = z0.height;
  out.code.reshape(W, H);  // every pixel written below (a serial fill of it cost the other thread's time)
  Test first{pyr, z0, pyr.levels() - 1, float(threshold * 8.0),
             pyr.cx - 0.5f, pyr.cy - 0.5f, pyr.inv_fx, pyr.inv_fy};
  // The columns' factors, past the last by a group of 16 (lanes beyond the
  // image read them; their cells read as empty).
  out.columns.resize(size_t(W) + 18);
  for (int c = -1; c < W + 17; ++c) out.columns[size_t(c + 1)] = (float(c) - first.pcx) * first.ifx;
  first.colx = out.columns.data() + 1;
  const int cell = levels.cell;
  if (cell > 0 && (levels.cells.width < (W + cell - 1) / cell || levels.cells.height < (H + cell - 1) / cell))
    fail_usage("estimate_occlusion: the level map's cells do not cover the image");
  if (cell <= 0 && (levels.level.width != W || levels.level.height != H))
    fail_usage("estimate_occlusion: the level map is not the image's size");
  size_t removed = 0, kept = 0;
#if SSVIS_WIDE
  const bool wide = wide_simd();
#endif
  StealSegments steal(H, kStealRows);  // the rows' first run's (a second run takes its own)
  // A per-cell level map is read from its cells: where a cell spans whole
  // groups of 16 pixels (cells of 16, the default, 32, ...), the row kernels
  // take each group's level from its cell; else each row's cells are
  // expanded into a row of the thread's own (each pixel's cell's level;
  // background pixels are not tested). (Expanded for cells of 16 too, by a
  // memset a cell, the occlusion test took 0.1-0.2 ms more a frame.)
  const bool whole = cell > 0 && cell % 16 == 0, expand = cell > 0 && !whole;
  if (expand) out.row_levels.resize(size_t(W) * size_t(steal.threads()));
  // The rows, and again with every tested pixel tested one by one where the
  // row kernels' estimates are not trusted (estimates_hold).
  float zlo = INFINITY, zhi = 0;  // the depths the row kernels tested
  size_t again = 0;  // the pixels they tested again one by one
  auto rows = [&](const Test& t, StealSegments& segments) {
#pragma omp parallel num_threads(segments.threads()) reduction(+ : removed, kept, again) reduction(min : zlo) \
    reduction(max : zhi)
    {
      uint8_t* own = expand ? out.row_levels.data() + size_t(W) * size_t(omp_get_thread_num()) : nullptr;
      int expanded = -1;  // the row of cells `own` holds (each serves `cell` rows)
      for (StealRange r(segments); r.next();)
        for (int y = int(r.begin); y < int(r.end); ++y) {
          const RowLevels lv{cell > 0 ? &levels.cells.at(0, y / cell) : nullptr, whole ? cell : 0,
                             cell > 0 ? own : &levels.level.at(0, y)};
          if (expand && y / cell != expanded) {
            expanded = y / cell;
            for (int x0 = 0, cx = 0; x0 < W; x0 += cell, ++cx)
              std::memset(own + x0, lv.cells[cx], size_t(std::min(cell, W - x0)));
          }
#if SSVIS_WIDE
          if (wide) {
            at16::occlusion_row(t, y, lv, out.code, removed, kept, zlo, zhi, again);
            continue;
          }
#endif
#if defined(__AVX2__)
          at8::occlusion_row(t, y, lv, out.code, removed, kept, zlo, zhi, again);
#else
          const float* z = &z0.at(0, y);
          uint8_t* code = &out.code.at(0, y);  // a row pointer: byte stores may alias the image's address
          for (int x = 0; x < W; ++x)
            if (z[x] < INFINITY)
              test_pixel(t, x, y, lv.at(x), code[x], removed, kept);
            else
              code[x] = kMaskEmpty;  // background: not tested
#endif
        }
    }
  };
  rows(first, steal);
  out.one_by_one = !estimates_hold(first, zlo, zhi);
  if (out.one_by_one) {
    Test exact = first;
    exact.estimates = false;
    removed = kept = again = 0;
    StealSegments again_steal(H, kStealRows);
    rows(exact, again_steal);
  }
  out.removed = removed;
  out.kept = kept;
  out.tested_again = again;
}

void keep_all(const PointImage& points, OcclusionMask& out) {
  out.code.reshape(points.index.width, points.index.height);  // every pixel written below
  // Raw pointers: through the images, the byte stores (which may alias any
  // memory) would reload the buffers' addresses every pixel.
  const uint32_t* index = points.index.data.data();
  uint8_t* code = out.code.data.data();
  const int64_t n = int64_t(out.code.size());
  size_t kept = 0;
#pragma omp parallel for simd schedule(static) reduction(+ : kept)
  for (int64_t i = 0; i < n; ++i) {
    const bool has = index[i] != kNoPoint;
    code[i] = has ? kMaskKept : kMaskEmpty;
    kept += has;
  }
  out.removed = 0;
  out.kept = kept;
  out.one_by_one = false;
  out.tested_again = 0;
}

}  // namespace ssvis
