// Stage 5: pull-push interpolation of depth and color (Gortler, Grzeszczuk,
// Szeliski, Cohen 1996, "The Lumigraph"; Marroquim, Kraus, Cavalcanti 2007,
// "Efficient point-based rendering using image reconstruction").
#include <omp.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"
#include "lanes.hpp"
#include "shade_row.hpp"
#include "steal.hpp"

namespace ssvis {

using V4 = std::array<float, 4>;  // r, g, b, z

namespace {

// The bilinear (9/3/3/1) blend of the parents of child (x, y): the nearest
// parent and the one beside it in each axis; parents outside the image are
// dropped (sb < 1 then renormalizes).
struct Up {
  float sb = 0, swb = 0;  // sum of blend weights; of blend weight x parent weight
  V4 acc{0, 0, 0, 0};     // sum of blend weight x parent weight x parent value
};
// Child (x, y)'s parents: columns xs[0] = x >> 1 (blend 3/4) and xs[1] =
// xs[0] -+ 1 (1/4), rows ys likewise.
struct Parents {
  int xs[2], ys[2];
  explicit Parents(int x, int y) {
    const int px = x >> 1, py = y >> 1;
    xs[0] = px, xs[1] = (x & 1) ? px + 1 : px - 1;
    ys[0] = py, ys[1] = (y & 1) ? py + 1 : py - 1;
  }
};
constexpr float kBlend[2] = {0.75f, 0.25f};

inline Up gather_parents(const Image<float>& pw, const Image<V4>& pv, int x, int y) {
  const Parents par(x, y);
  const int *xs = par.xs, *ys = par.ys;
  const float* bw = kBlend;
  Up u;
  for (int j = 0; j < 2; ++j) {
    if (ys[j] < 0 || ys[j] >= pw.height) continue;
    for (int i = 0; i < 2; ++i) {
      if (xs[i] < 0 || xs[i] >= pw.width) continue;
      const float b = bw[i] * bw[j];
      u.sb += b;
      const float wp = pw.at(xs[i], ys[j]);
      if (wp <= 0) continue;
      const V4& c = pv.at(xs[i], ys[j]);
      for (int ch = 0; ch < 4; ++ch) u.acc[ch] += b * wp * c[ch];
      u.swb += b * wp;
    }
  }
  return u;
}

// gather_parents for level 0, which takes each parent column's two rows
// first (3/4, 1/4) and then the two columns: the order in which the
// level-0 pass's vector kernels (fill_rows.inl), which combine the rows of
// each parent texel once for its four children, and the GL fill_push pass
// at level 0 sum them. The same sb; swb and acc alike in reals.
inline Up gather_parents_level0(const Image<float>& pw, const Image<V4>& pv, int x, int y) {
  const Parents par(x, y);
  const int *xs = par.xs, *ys = par.ys;
  const float* bw = kBlend;
  Up u;
  for (int i = 0; i < 2; ++i) {
    if (xs[i] < 0 || xs[i] >= pw.width) continue;
    float sbc = 0, wc = 0;
    V4 col{0, 0, 0, 0};
    for (int j = 0; j < 2; ++j) {
      if (ys[j] < 0 || ys[j] >= pw.height) continue;
      sbc += bw[j];
      const float wp = pw.at(xs[i], ys[j]);
      if (wp <= 0) continue;
      const float bwp = bw[j] * wp;
      const V4& c = pv.at(xs[i], ys[j]);
      for (int ch = 0; ch < 4; ++ch) col[ch] += bwp * c[ch];
      wc += bwp;
    }
    u.sb += bw[i] * sbc;
    for (int ch = 0; ch < 4; ++ch) u.acc[ch] += bw[i] * col[ch];
    u.swb += bw[i] * wc;
  }
  return u;
}

// One pull level: each texel of the level above a cw x ch level is the
// weighted mean of its 2x2 children (fewer at the right and bottom edges),
// with weight min(1, sum); child(x, y, acc, sw) adds one child's weight x
// value to acc and its weight to sw.
template <class Child>
void pull_level(int cw, int ch, Image<float>& pw, Image<V4>& pv, Child child) {
  const int w = (cw + 1) / 2, h = (ch + 1) / 2;
  pw.reshape(w, h);
  pv.reshape(w, h);
  StealSegments steal(h, kStealRows);
#pragma omp parallel num_threads(steal.threads())
  for (StealRange r(steal); r.next();)
    for (int y = int(r.begin); y < int(r.end); ++y)
      for (int x = 0; x < w; ++x) {
        float sw = 0;
        V4 acc{0, 0, 0, 0};
        for (int dy = 0; dy < 2 && 2 * y + dy < ch; ++dy)
          for (int dx = 0; dx < 2 && 2 * x + dx < cw; ++dx) child(2 * x + dx, 2 * y + dy, acc, sw);
        if (sw > 0)
          for (int c = 0; c < 4; ++c) acc[c] /= sw;
        pw.at(x, y) = std::min(1.0f, sw);
        pv.at(x, y) = acc;
      }
}

// The albedo as the vector passes read it: one word a pixel (see
// PixelAlbedo), or None where the fill runs pixel by pixel and texel by
// texel (an albedo image).
struct WideAlbedo {
  enum Kind { None, Color, Intensity, Gray } kind = None;
  const uint32_t* word = nullptr;
};

#if defined(__AVX2__)
// The level-0 pass's inputs and outputs, for fill_group (fill_rows.inl).
struct Level0 {
  int W;
  const uint8_t* code;
  const float* depth;
  WideAlbedo albedo;
  bool test_background;
  int top, top_w, sectors;       // the background test's top level, its width, the closed sectors it needs
  const uint8_t* nb0;            // level 0's closed sectors, per pixel
  const uint8_t* nb1;            // levels 1..top's, ORed, per level-1 cell (null when top = 0)
  int nb1_width;
  // Where a level-1 cell holds only background pixels (near1 0), and the
  // level-1 rows that have such a cell (see s.near1 in fill_impl); else null.
  const uint8_t* near1;
  const uint8_t* open_rows;
  const float* pw;               // level 1's weights
  const float* pv;               // level 1's values, r g b z per texel
  int pw_width, pw_height;
  float* depth_out;              // null: no depths written (FillOptions::depth false)
  uint8_t* background;           // (the weight and the color: row pointers passed to fill_row)
};

#endif  // __AVX2__

// Whether the N bytes at p are all 0, by one test of their words OR'd
// together (the kernels' runs of texels or cells that nothing reads).
template <size_t N>
[[gnu::always_inline]] inline bool zero_bytes(const uint8_t* p) {
  static_assert(N % 8 == 0);
  uint64_t q[N / 8];
  std::memcpy(q, p, sizeof q);
  uint64_t any = 0;
  for (uint64_t v : q) any |= v;
  return any == 0;
}

// The fill's passes at 8 lanes (at8) and 16 (at16).
#define SSVIS_KERNELS "fill_rows.inl"
#include "at_each_width.inl"

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
// The neighbour bytes of a level's row inside (columns 1 .. w - 2), 64
// cells a step: bit d set where neighbour d (see fill_impl) is nonzero,
// from the rows above (up), at (mid) and below (dn). The same bytes as the
// loop there, which GCC's AVX2 code ran at about a cycle a cell (the
// neighbour bytes took 0.19 ms of the room's fill).
void neighbour_bytes_wide(const uint8_t* up, const uint8_t* mid, const uint8_t* dn, int w, uint8_t* out) {
  for (int x = 1; x < w - 1; x += 64) {
    const int n = std::min(64, w - 1 - x);
    const __mmask64 m = n == 64 ? ~__mmask64(0) : (__mmask64(1) << n) - 1;
    auto nonzero = [m](const uint8_t* p) {
      const __m512i v = _mm512_maskz_loadu_epi8(m, p);
      return _mm512_test_epi8_mask(v, v);
    };
    const __mmask64 bit[8] = {nonzero(up + x - 1), nonzero(up + x),     nonzero(up + x + 1), nonzero(mid + x + 1),
                              nonzero(dn + x + 1), nonzero(dn + x),     nonzero(dn + x - 1), nonzero(mid + x - 1)};
    __m512i r = _mm512_setzero_si512();
    for (int d = 0; d < 8; ++d) r = _mm512_mask_add_epi8(r, bit[d], r, _mm512_set1_epi8(char(1 << d)));
    _mm512_mask_storeu_epi8(out + x, m, r);
  }
}
SSVIS_WIDE_END
#endif

// A row of the 2 x 2 blocks' OR (1 or 0) of a level of bytes cw wide, from
// its rows r0 and r1 (at the bottom edge the same row twice): whole blocks
// without a clamp, so that the loop vectorizes, then the odd last column's
// block, if any.
inline void or_blocks_row(const uint8_t* r0, const uint8_t* r1, int cw, uint8_t* out) {
  const int pairs = cw / 2;
#pragma omp simd
  for (int x = 0; x < pairs; ++x) out[x] = (r0[2 * x] | r0[2 * x + 1] | r1[2 * x] | r1[2 * x + 1]) != 0;
  if (cw & 1) out[pairs] = (r0[2 * pairs] | r1[2 * pairs]) != 0;
}

// Level 0 of the pull-push is never stored: a kept pixel has weight 1 and
// (albedo, depth), any other weight 0, so the first pull reads the point
// image directly and the last push writes the output. `albedo(i)` gives
// pixel i's albedo.
// With `shading` (no eye-dome lighting) the pixels are shaded into
// `shaded` as they are filled: the vector groups from their registers, the
// groups that hold a pixel filled one by one (the rows' first and last, see
// fill_row) and the pixel-by-pixel rows from a row of this thread's in
// s.rows_*; out.weight and out.color are left empty.
template <class Albedo>
void fill_impl(const Image<float>& depths, const OcclusionMask& mask, Albedo albedo, [[maybe_unused]] const WideAlbedo& wide,
               const FillOptions& options, FillScratch& s, FilledImage& out, const ShadeOptions* shading = nullptr,
               Image<Rgb8>* shaded = nullptr) {
  const int W = depths.width, H = depths.height;
  // Levels: 0 is the image; stop at 1x1 or at options.levels.
  int levels = 1;
  for (int w = W, h = H; levels <= std::max(0, options.levels) && (w > 1 || h > 1); ++levels)
    w = (w + 1) / 2, h = (h + 1) / 2;
  s.w.resize(size_t(levels));
  s.v.resize(size_t(levels));
  const uint8_t* code = mask.code.data.data();
  const float* depth = depths.data.data();
  // Fewer than half the pixels with a point: the row kernels' tests for
  // work that no pixel reads (the pull's groups with nothing to average,
  // the near cells and what they spare) run; otherwise the kernels are
  // those without the tests (template arguments: the tests' mere presence
  // cost the room's fill 0.1 ms, see pull1_row).
  [[maybe_unused]] const bool sparse = 2 * (mask.kept + mask.removed) < size_t(W) * size_t(H);

  // Pull: weighted mean of the 2x2 children, weight min(1, sum). Level 1
  // from the point image (children of weight 1 or 0: the same sums).
#if defined(__AVX2__)
  // Where the albedo is one word a pixel, every pass goes 16 (AVX-512) or
  // 8 pixels at a time (the same bits): level 1 of the pull and the level-0
  // pass a lane a pixel, the levels between 4 or 2 texels a register. An
  // albedo image takes the per-pixel and per-texel path throughout.
  const bool lanes = wide.kind != WideAlbedo::None;
#if SSVIS_WIDE
  const bool lanes16 = lanes && wide_simd();
#endif
  const bool use_lanes = lanes && levels > 1;  // level 1 and the level-0 pass
  if (use_lanes) {
    // Without FillOptions::depth no depth is stored, and level 1's z is
    // left 0 (the push's z then unread): the depths are not read.
    const float* const pull_depth = options.depth ? depth : nullptr;
    Image<float>& pw = s.w[1];
    Image<V4>& pv = s.v[1];
    pw.reshape((W + 1) / 2, (H + 1) / 2);
    pv.reshape(pw.width, pw.height);
    {
      StealSegments steal(pw.height, kStealRows);
#pragma omp parallel num_threads(steal.threads())
      for (StealRange r(steal); r.next();)
        for (int y = int(r.begin); y < int(r.end); ++y) {
#if SSVIS_WIDE
          if (lanes16) {
            at16::pull1_row_at(sparse, code, pull_depth, wide, W, H, y, pw.data.data(), pv.data.data()->data());
            continue;
          }
#endif
          at8::pull1_row_at(sparse, code, pull_depth, wide, W, H, y, pw.data.data(), pv.data.data()->data());
        }
    }
  } else
#endif
  if (levels > 1)
    pull_level(W, H, s.w[1], s.v[1], [&](int xx, int yy, V4& acc, float& sw) {
      const size_t i = size_t(yy) * size_t(W) + size_t(xx);
      if (code[i] != kMaskKept) return;
      const Vec3f c = albedo(i);
      acc[0] += c.x, acc[1] += c.y, acc[2] += c.z, acc[3] += depth[i];
      sw += 1.0f;
    });
  for (int k = 2; k < levels; ++k) {
    const Image<float>& cw = s.w[size_t(k - 1)];
    const Image<V4>& cv = s.v[size_t(k - 1)];
#if defined(__AVX2__)
    if (lanes) {
      Image<float>& pw = s.w[size_t(k)];
      Image<V4>& pv = s.v[size_t(k)];
      pw.reshape((cw.width + 1) / 2, (cw.height + 1) / 2);
      pv.reshape(pw.width, pw.height);
      {
        StealSegments steal(pw.height, kStealRows);
#pragma omp parallel num_threads(steal.threads())
        for (StealRange r(steal); r.next();)
          for (int y = int(r.begin); y < int(r.end); ++y) {
#if SSVIS_WIDE
            if (lanes16) {
              at16::pull_row_at(sparse, cw.data.data(), cv.data.data()->data(), cw.width, cw.height, y, pw.data.data(),
                                pv.data.data()->data());
              continue;
            }
#endif
            at8::pull_row_at(sparse, cw.data.data(), cv.data.data()->data(), cw.width, cw.height, y, pw.data.data(),
                             pv.data.data()->data());
          }
      }
      continue;
    }
#endif
    pull_level(cw.width, cw.height, s.w[size_t(k)], s.v[size_t(k)],
               [&](int xx, int yy, V4& acc, float& sw) {
                 const float wc = cw.at(xx, yy);
                 if (wc <= 0) return;
                 const V4& c = cv.at(xx, yy);
                 for (int ch = 0; ch < 4; ++ch) acc[ch] += wc * c[ch];
                 sw += wc;
               });
  }

  // Background test on an occupancy pyramid of the projected points, kept or
  // removed: a removed point still shows that a surface lies that way. Each
  // cell of each level first gathers the occupancy of its 8 neighbours into a
  // byte (bit d = sector d); a pixel then ORs one byte per level.
  // (The decision itself is taken per empty pixel in the last pass below.)
  s.background.reshape(W, H);
  const bool test_background = options.background_sectors > 0;
  const int top = std::min(levels - 1, std::max(0, options.background_levels));
  uint8_t decide[16][256];
  const uint8_t* nb0 = nullptr;  // level 0's closed sectors, per pixel
  const uint8_t* nb1 = nullptr;  // levels 1..top's, ORed, per level-1 cell
  int nb1_width = 0, top_w = 0, top_h = 0;
  if (test_background) {
    constexpr int kDx[8] = {-1, 0, 1, 1, 1, 0, -1, -1};
    constexpr int kDy[8] = {-1, -1, -1, 0, 1, 1, 1, 0};
    s.occupied.resize(size_t(top + 1));
    s.neighbours.resize(size_t(top + 1));
    // Level 0's occupancy is the mask itself (a code is nonzero where a
    // point was projected): not stored, read as code != 0.
    s.occupied[0] = Image<uint8_t>();
    for (int k = 1; k <= top; ++k) {
      const Image<uint8_t>& c = k == 1 ? mask.code : s.occupied[size_t(k - 1)];
      s.occupied[size_t(k)].reshape((c.width + 1) / 2, (c.height + 1) / 2);
    }
    for (int k = 0; k <= top; ++k) {
      const Image<uint8_t>& o = k == 0 ? mask.code : s.occupied[size_t(k)];
      s.neighbours[size_t(k)].reshape(o.width, o.height);
    }
#if SSVIS_WIDE
    const bool wide_bytes = wide_simd();
#endif
    // One parallel region for the three steps below, each level's rows in
    // even shares (byte passes of a few hundredths of a millisecond; a
    // region a level, 12 in all, cost about 3 us each), a barrier where a
    // level reads the one before.
#pragma omp parallel num_threads(std::min(omp_get_max_threads(), kStealMaxThreads))
    {
      // The occupancy of levels 1..top: each cell the OR of its 2 x 2 block.
      for (int k = 1; k <= top; ++k) {
        const Image<uint8_t>& c = k == 1 ? mask.code : s.occupied[size_t(k - 1)];
        Image<uint8_t>& p = s.occupied[size_t(k)];
#pragma omp for schedule(static)
        for (int y = 0; y < p.height; ++y) {
          // Row pointers: through the images, each byte store (which may
          // alias any memory) would reload their addresses.
          or_blocks_row(&c.at(0, 2 * y), &c.at(0, std::min(2 * y + 1, c.height - 1)), c.width, &p.at(0, y));
        }
      }
      // Each level's neighbour bytes (from its own occupancy: no barrier
      // between the levels, one after them).
      for (int k = 0; k <= top; ++k) {
        const Image<uint8_t>& o = k == 0 ? mask.code : s.occupied[size_t(k)];
        Image<uint8_t>& nb = s.neighbours[size_t(k)];
        const int ow = o.width, oh = o.height;
        // Cells at the edge, with bounds checks.
        auto edge_cell = [&](int x, int y) {
          uint8_t bits = 0;
          for (int d = 0; d < 8; ++d) {
            const int nx = x + kDx[d], ny = y + kDy[d];
            if (nx >= 0 && ny >= 0 && nx < ow && ny < oh && o.at(nx, ny) != 0) bits |= uint8_t(1u << d);
          }
          nb.at(x, y) = bits;
        };
#pragma omp for schedule(static) nowait
        for (int y = 0; y < oh; ++y) {
          if (y == 0 || y == oh - 1 || ow < 3) {
            for (int x = 0; x < ow; ++x) edge_cell(x, y);
            continue;
          }
          edge_cell(0, y);
          edge_cell(ow - 1, y);
          // Inside: the 8 neighbours' 0/1 bytes shifted into place (bit d =
          // sector d: (-1,-1) (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1) (-1,0)).
          const uint8_t* up = &o.at(0, y - 1);
          const uint8_t* mid = &o.at(0, y);
          const uint8_t* dn = &o.at(0, y + 1);
          uint8_t* out = &nb.at(0, y);
#if SSVIS_WIDE
          if (wide_bytes) {
            neighbour_bytes_wide(up, mid, dn, ow, out);
            continue;
          }
#endif
#pragma omp simd
          for (int x = 1; x < ow - 1; ++x)
            out[x] = uint8_t((up[x - 1] != 0) | (up[x] != 0) << 1 | (up[x + 1] != 0) << 2 |
                             (mid[x + 1] != 0) << 3 | (dn[x + 1] != 0) << 4 | (dn[x] != 0) << 5 |
                             (dn[x - 1] != 0) << 6 | (mid[x - 1] != 0) << 7);
        }
      }
#pragma omp barrier
      // OR each level's bits into the level below, from the top down: cell
      // (x, y) of level k then holds the OR of levels k..top above it, and a
      // pixel needs two bytes instead of top + 1.
      for (int k = top - 1; k >= 1; --k) {
        Image<uint8_t>& nb = s.neighbours[size_t(k)];
        const Image<uint8_t>& up = s.neighbours[size_t(k + 1)];
#pragma omp for schedule(static)
        for (int y = 0; y < nb.height; ++y) {
          uint8_t* row = &nb.at(0, y);  // row pointers, as above
          const uint8_t* above = &up.at(0, y >> 1);
          const int w = nb.width, pairs = w / 2;
          // Two cells a parent, so that the loop vectorizes; then the odd
          // last cell, if any.
#pragma omp simd
          for (int x = 0; x < pairs; ++x) {
            row[2 * x] |= above[x];
            row[2 * x + 1] |= above[x];
          }
          if (w & 1) row[w - 1] |= above[w >> 1];
        }
      }
    }
    // The decision for each closed byte, per border case (bit 0 left, 1
    // right, 2 top, 3 bottom cell on the top level): sectors whose cell on
    // the top level leaves the image are not counted, so a pixel near the
    // border needs the same share of its remaining sectors closed.
    for (int f = 0; f < 16; ++f) {
      unsigned inside = 0xffu;
      if (f & 1) inside &= ~0xc1u;  // sectors 0, 6, 7 (left)
      if (f & 2) inside &= ~0x1cu;  // 2, 3, 4 (right)
      if (f & 4) inside &= ~0x07u;  // 0, 1, 2 (up)
      if (f & 8) inside &= ~0x70u;  // 4, 5, 6 (down)
      for (unsigned c = 0; c < 256; ++c)
        decide[f][c] = 8 * std::popcount(c & inside) < options.background_sectors * std::popcount(inside);
    }
    const Image<uint8_t>& ot = top == 0 ? mask.code : s.occupied[size_t(top)];
    top_w = ot.width, top_h = ot.height;
    nb0 = s.neighbours[0].data.data();
    if (top >= 1) nb1 = s.neighbours[1].data.data(), nb1_width = s.neighbours[1].width;
  }

  // Level-1 cells that hold a point or have one among their neighbours on
  // levels 1 to top (s.near1: occupied or nb1 nonzero), and the level-1
  // rows with a cell that has neither (s.open_rows). The pixels of such an
  // open cell are empty with no sector closed (their level-0 neighbours lie
  // in the cell's level-1 neighbours), which is background in every border
  // case that occurs (all but that of a top level of 1 x 1 cell): around a
  // scan, most of the image. Not without the background test, or with a
  // top level of 0 (no nb1), nor for an image that is not sparse (the
  // kernels' tests then compiled out: see pull1_row).
  bool open_background = sparse && test_background && top >= 1 && levels > 1;
  for (int f = 0; f < 16 && open_background; ++f) {
    // Left and right at once only on a top level one cell wide, top and
    // bottom only on one a cell high.
    const bool occurs = !((f & 1) && (f & 2) && top_w > 1) && !((f & 4) && (f & 8) && top_h > 1);
    if (occurs) open_background = decide[f][0] != 0;
  }
  bool any_open = false;  // some level-1 cell is not near
  if (open_background) {
    const Image<uint8_t>& occupied = s.occupied[1];
    s.near1.reshape(occupied.width, occupied.height);
    s.open_rows.resize(size_t(occupied.height));
    {
      StealSegments steal(occupied.height, kStealRows);
#pragma omp parallel num_threads(steal.threads())
      for (StealRange r(steal); r.next();)
        for (int y = int(r.begin); y < int(r.end); ++y) {
          const uint8_t* o = &occupied.at(0, y);
          const uint8_t* n = nb1 + size_t(y) * size_t(nb1_width);
          uint8_t* near = &s.near1.at(0, y);
          uint8_t all = 1;
#pragma omp simd reduction(& : all)
          for (int x = 0; x < occupied.width; ++x) {
            near[x] = uint8_t((o[x] | n[x]) != 0);
            all &= near[x];
          }
          s.open_rows[size_t(y)] = uint8_t(!all);
        }
    }
    for (uint8_t open : s.open_rows) any_open |= open != 0;
  }

  // The texels whose pushed value may be read (s.read, levels 1 to
  // levels - 2), so that the push computes only those; the others are left
  // as pulled, and no pixel's output reads them. A texel is read by the
  // children of its 4 x 4 window below (child x reads parents x >> 1 and
  // x >> 1 -+ 1), so the parents of a set of children lie within one texel
  // of their 2 x 2 blocks: the blocks' OR, dilated by one, is a superset.
  // On level 1 the children are the pixels that take the push (not kept,
  // not background): a block has none unless it is near (s.near1). On the
  // bench path of table_scene_lms400.pcd a quarter of level 1's texels are
  // read, and the fill 2.11 -> 1.95 ms in a driver alternating the two
  // frame by frame.
  // (With no cell open, as in most frames of a room, every texel is read.)
  const bool prune = !options.push_every_texel && levels >= 3 && any_open;
  if (prune) {
    s.read.resize(size_t(levels - 1));
    s.read[0] = Image<uint8_t>();
    Image<uint8_t>& blocks = s.read_blocks;
    for (int k = 1; k <= levels - 2; ++k) {
      const int w = s.w[size_t(k)].width, h = s.w[size_t(k)].height;
      if (k > 1) {
        // The 2 x 2 blocks' OR of level k - 1's read.
        blocks.reshape(w, h);
        const Image<uint8_t>& below = s.read[size_t(k - 1)];
        for (int y = 0; y < h; ++y)
          or_blocks_row(&below.at(0, 2 * y), &below.at(0, std::min(2 * y + 1, below.height - 1)), below.width,
                        &blocks.at(0, y));
      }
      // The blocks dilated by one (on this thread: a third of a byte a
      // pixel in all, less than a parallel region costs).
      const Image<uint8_t>& b = k == 1 ? s.near1 : blocks;
      Image<uint8_t>& read = s.read[size_t(k)];
      read.reshape(w, h);
      for (int y = 0; y < h; ++y) {
        const uint8_t* up = &b.at(0, std::max(y - 1, 0));
        const uint8_t* mid = &b.at(0, y);
        const uint8_t* dn = &b.at(0, std::min(y + 1, h - 1));
        uint8_t* o = &read.at(0, y);
        auto at = [&](int x) { return uint8_t(up[x] | mid[x] | dn[x]); };
        o[0] = uint8_t(at(0) | at(std::min(1, w - 1)));
#pragma omp simd
        for (int x = 1; x < w - 1; ++x)
          o[x] = up[x - 1] | up[x] | up[x + 1] | mid[x - 1] | mid[x] | mid[x + 1] | dn[x - 1] | dn[x] | dn[x + 1];
        if (w > 1) o[w - 1] = uint8_t(at(w - 2) | at(w - 1));
      }
    }
  }

  // Push: blend each level with the bilinear interpolation of its parents.
  for (int k = levels - 2; k >= 1; --k) {
    const Image<float>& pw = s.w[size_t(k + 1)];
    const Image<V4>& pv = s.v[size_t(k + 1)];
    Image<float>& cw = s.w[size_t(k)];
    Image<V4>& cv = s.v[size_t(k)];
    // By value, and a copy for the texel-by-texel loop (see pixel below).
    const Image<float>* const parent_w = &pw;
    const Image<V4>* const parent_v = &pv;
    float* const wd = cw.data.data();
    V4* const vd = cv.data.data();
    const int cww = cw.width;
    const uint8_t* const read = prune ? s.read[size_t(k)].data.data() : nullptr;  // null: every texel
    auto texel = [=](int x, int y) {
      const size_t i = size_t(y) * size_t(cww) + size_t(x);
      if (read && !read[i]) return;
      const float w0 = wd[i];
      if (w0 >= 1.0f) return;
      const Up u = gather_parents(*parent_w, *parent_v, x, y);
      const float sb = u.sb, swb = u.swb;
      const V4& acc = u.acc;
      if (!(swb > 0)) return;
      const float wup = swb / sb;  // parents' weight, 0..1
      const float a = (1.0f - w0) * wup;
      const float total = w0 + a;
      V4& v = vd[i];
      for (int ch = 0; ch < 4; ++ch) v[ch] = (w0 * v[ch] + (1.0f - w0) * acc[ch] / sb) / total;
      wd[i] = total;
    };
    {
      StealSegments steal(cw.height, kStealRows);
#pragma omp parallel num_threads(steal.threads())
      for (StealRange r(steal); r.next();)
        for (int y = int(r.begin); y < int(r.end); ++y) {
#if SSVIS_WIDE
          if (lanes16) {
            at16::push_row_at(pw.data.data(), pv.data.data()->data(), pw.width, pw.height, cw.data.data(),
                              cv.data.data()->data(), cw.width, y, read, texel);
            continue;
          }
#endif
#if defined(__AVX2__)
          if (lanes) {
            at8::push_row_at(pw.data.data(), pv.data.data()->data(), pw.width, pw.height, cw.data.data(),
                             cv.data.data()->data(), cw.width, y, read, texel);
            continue;
          }
#endif
          auto one_texel = texel;
          for (int x = 0; x < cww; ++x) one_texel(x, y);
        }
    }
  }

  // Level 0: kept pixels keep their point (weight 1); the others take the
  // push from level 1 (w0 = 0: v = (up(v) / sb) / total, total = up(w)),
  // unless the background test says background. Written as the output.
  // Without FillOptions::depth no depth is written, and its storage goes too.
  if (options.depth)
    out.depth.reshape(W, H);
  else
    out.depth = Image<float>{};
  const bool rows_only = shading != nullptr;
  if (rows_only) {
    // Their storage too: the frame state without them is 16 bytes a pixel smaller.
    out.weight = Image<float>{};
    out.color = Image<Vec3f>{};
    shaded->reshape(W, H);
  } else {
    out.weight.reshape(W, H);
    out.color.reshape(W, H);
  }
  const bool has_parent = levels > 1;
  const Image<float>* pw1 = has_parent ? &s.w[1] : nullptr;
  const Image<V4>* pv1 = has_parent ? &s.v[1] : nullptr;
  // Raw pointers: the byte stores below may alias any memory, so through
  // the images the compiler would reload each buffer's address per pixel.
  float* const od = options.depth ? out.depth.data.data() : nullptr;
  uint8_t* const obg = s.background.data.data();
  // One pixel, anywhere (fy: the row's border bits for the background
  // test; n1: its row of level 1's closed sectors; ow, oc: its row of the
  // weight and the color, from column 0).
  // Captured by value (decide by a pointer), and the pixel-by-pixel loop
  // below calls a copy that nothing else sees: by reference, every byte
  // store made the compiler reload the captured values (4.5 against 3.1 ms).
  const uint8_t(*const decided)[256] = decide;
  auto pixel = [=](int x, int y, int fy, const uint8_t* n1, float* ow, Vec3f* oc) __attribute__((always_inline)) {
    const size_t i = size_t(y) * size_t(W) + size_t(x);
    if (code[i] == kMaskKept) {
      ow[x] = 1.0f;
      if (od) od[i] = depth[i];
      oc[x] = albedo(i);
      obg[i] = 0;
      return;
    }
    ow[x] = 0.0f;
    if (od) od[i] = 0.0f;
    oc[x] = Vec3f{};
    // The background test, for a pixel with no point at all.
    uint8_t background = 0;
    if (test_background && code[i] == kMaskEmpty) {
      const int tx = x >> top;
      const int f = fy | (tx == 0 ? 1 : 0) | (tx == top_w - 1 ? 2 : 0);
      const unsigned closed = nb0[i] | (n1 ? n1[x >> 1] : 0u);
      background = decided[f][closed];
    }
    obg[i] = background;
    if (!has_parent || background) return;
    const Image<float>& pw = *pw1;
    const Image<V4>& pv = *pv1;
    const int px = x >> 1, py = y >> 1;
    const int qx = (x & 1) ? px + 1 : px - 1, qy = (y & 1) ? py + 1 : py - 1;
    if (qx >= 0 && qy >= 0 && qx < pw.width && qy < pw.height) {
      // All four parents inside: sb = 1 exactly, and a parent of weight 0
      // has value 0, so adding it changes nothing (the same bits as the
      // general path below, gather_parents_level0, without its branches):
      // each column's rows first, then the columns.
      const size_t pww = size_t(pw.width);
      const size_t j00 = size_t(py) * pww + size_t(px), j01 = size_t(py) * pww + size_t(qx);
      const size_t j10 = size_t(qy) * pww + size_t(px), j11 = size_t(qy) * pww + size_t(qx);
      const float b00 = 0.75f * pw.data[j00], b01 = 0.75f * pw.data[j01];
      const float b10 = 0.25f * pw.data[j10], b11 = 0.25f * pw.data[j11];
      const V4 &c00 = pv.data[j00], &c01 = pv.data[j01], &c10 = pv.data[j10], &c11 = pv.data[j11];
      const float swb = 0.75f * (b00 + b10) + 0.25f * (b01 + b11);
      if (!(swb > 0)) return;
      alignas(16) float r[4];
#if defined(__SSE2__)
      // The four channels at once: the same operations, so the same bits.
      const __m128 up = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(b00), _mm_loadu_ps(c00.data())),
                                   _mm_mul_ps(_mm_set1_ps(b10), _mm_loadu_ps(c10.data())));
      const __m128 uq = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(b01), _mm_loadu_ps(c01.data())),
                                   _mm_mul_ps(_mm_set1_ps(b11), _mm_loadu_ps(c11.data())));
      const __m128 a = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(0.75f), up), _mm_mul_ps(_mm_set1_ps(0.25f), uq));
      _mm_store_ps(r, _mm_div_ps(a, _mm_set1_ps(swb)));  // (a / sb) / total with sb = 1, total = swb
#else
      for (int ch = 0; ch < 4; ++ch) {
        const float up = b00 * c00[ch] + b10 * c10[ch], uq = b01 * c01[ch] + b11 * c11[ch];
        r[ch] = (0.75f * up + 0.25f * uq) / swb;  // (a / sb) / total with sb = 1, total = swb
      }
#endif
      ow[x] = std::min(1.0f, swb);
      if (od) od[i] = r[3];
      oc[x] = Vec3f{r[0], r[1], r[2]};
      return;
    }
    const Up u = gather_parents_level0(pw, pv, x, y);
    const float sb = u.sb, swb = u.swb;
    const V4& acc = u.acc;
    const float total = swb / sb;  // 0 + (1 - 0) x up(w)
    if (!(swb > 0) || !(total > 0)) return;
    ow[x] = std::min(1.0f, total);
    if (od) od[i] = acc[3] / sb / total;
    oc[x] = Vec3f{acc[0] / sb / total, acc[1] / sb / total, acc[2] / sb / total};
  };
#if defined(__AVX2__)
  const Background row_shade(shading ? shading->background : Rgb8{});
  Level0 l0{};  // for fill_row
  if (use_lanes) {
    l0.W = W;
    l0.code = code;
    l0.depth = depth;
    l0.albedo = wide;
    l0.test_background = test_background;
    l0.top = top;
    l0.top_w = top_w;
    l0.sectors = options.background_sectors;
    l0.nb0 = nb0;
    l0.nb1 = nb1;
    l0.nb1_width = nb1_width;
    l0.near1 = any_open ? s.near1.data.data() : nullptr;
    l0.open_rows = any_open ? s.open_rows.data() : nullptr;
    l0.pw = pw1->data.data();
    l0.pv = pv1->data.data()->data();
    l0.pw_width = pw1->width;
    l0.pw_height = pw1->height;
    l0.depth_out = od;
    l0.background = obg;
  }
#endif
  {
    StealSegments steal(H, kStealRows);
    if (rows_only) {
      s.rows_weight.reshape(W, steal.threads());
      s.rows_color.reshape(W, steal.threads());
    }
#pragma omp parallel num_threads(steal.threads())
    {
      // This thread's rows of the weight and the color, when only rows are kept.
      const int tid = omp_get_thread_num();
      float* const row_w = rows_only ? &s.rows_weight.at(0, tid) : nullptr;
      Vec3f* const row_c = rows_only ? &s.rows_color.at(0, tid) : nullptr;
      for (StealRange r(steal); r.next();)
        for (int y = int(r.begin); y < int(r.end); ++y) {
          const int ty = y >> top;
          const int fy = (ty == 0 ? 4 : 0) | (ty == top_h - 1 ? 8 : 0);
          const uint8_t* n1 = nb1 ? nb1 + size_t(y >> 1) * size_t(nb1_width) : nullptr;
          float* const ow = rows_only ? row_w : &out.weight.at(0, y);
          Vec3f* const oc = rows_only ? row_c : &out.color.at(0, y);
#if defined(__AVX2__)
          if (use_lanes) {
            // Without lighting each group is shaded from its registers;
            // fill_row_rest does what fill_row leaves (kept out of that
            // kernel: inlined there, the pixel path slowed the groups).
            auto one = [&](int x, int yy) __attribute__((always_inline)) { pixel(x, yy, fy, n1, ow, oc); };
            const Background* const rs = rows_only ? &row_shade : nullptr;
            Rgb8* const srow = rows_only ? &shaded->at(0, y) : nullptr;
            const bool open = l0.near1 && l0.open_rows[y >> 1];  // (fill_row<open>)
#if SSVIS_WIDE
            if (lanes16) {
              if (const unsigned rest = open ? at16::fill_row<true>(l0, y, fy, ow, &oc->x, rs, srow)
                                             : at16::fill_row<false>(l0, y, fy, ow, &oc->x, rs, srow))
                at16::fill_row_rest(l0, y, rest, ow, &oc->x, rs, srow, one);
              continue;
            }
#endif
            if (const unsigned rest = open ? at8::fill_row<true>(l0, y, fy, ow, &oc->x, rs, srow)
                                           : at8::fill_row<false>(l0, y, fy, ow, &oc->x, rs, srow))
              at8::fill_row_rest(l0, y, rest, ow, &oc->x, rs, srow, one);
            continue;
          }
#endif
          auto one_pixel = pixel;
          for (int x = 0; x < W; ++x) one_pixel(x, y, fy, n1, ow, oc);
          if (rows_only) shade_plain_row(ow, oc, *shading, W, &shaded->at(0, y));
        }
    }
  }
}

}  // namespace

void fill(const PointImage& points, const OcclusionMask& mask, const Image<Vec3f>& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out) {
  fill_impl(points.depth, mask, [&](size_t i) { return albedo.data[i]; }, WideAlbedo{}, options, scratch, out);
}

namespace {

// The fill from albedo words, shading each row as it is filled when
// `shading` is given. `depths`: the kept pixels' (any value elsewhere).
void fill_words(const Image<float>& depths, const OcclusionMask& mask, const PixelAlbedo& albedo,
                const FillOptions& options, FillScratch& scratch, FilledImage& out, const ShadeOptions* shading,
                Image<Rgb8>* shaded) {
  const uint32_t* word = albedo.word.data.data();
  switch (albedo.source) {
    case AlbedoSource::Color: {
      // decode_color's quotients, looked up.
      static const std::array<float, 256> unit = [] {
        std::array<float, 256> u{};
        for (uint32_t v = 0; v < 256; ++v) u[v] = decode_color(v).x;
        return u;
      }();
      fill_impl(
          depths, mask,
          [&](size_t i) {
            const uint32_t c = word[i];
            return Vec3f{unit[red(c)], unit[green(c)], unit[blue(c)]};
          },
          WideAlbedo{WideAlbedo::Color, word}, options, scratch, out, shading, shaded);
      break;
    }
    case AlbedoSource::Intensity:
      fill_impl(depths, mask, [&](size_t i) { return decode_gray(word[i]); },
                WideAlbedo{WideAlbedo::Intensity, word}, options, scratch, out, shading, shaded);
      break;
    case AlbedoSource::Gray:
      fill_impl(depths, mask, [](size_t) { return Vec3f{0.8f, 0.8f, 0.8f}; },
                WideAlbedo{WideAlbedo::Gray, nullptr}, options, scratch, out, shading, shaded);
      break;
  }
}

void fill_and_shade_words(const Image<float>& depths, const OcclusionMask& mask, const PixelAlbedo& albedo,
                          const FillOptions& fill_options, const ShadeOptions& shading, FillScratch& scratch,
                          Image<float>& log_depth, FilledImage& out, Image<Rgb8>& color) {
  if (shading.edl) {  // the lighting reads the filled depths around each pixel: a pass of its own
    FillOptions with_depth = fill_options;
    with_depth.depth = true;
    fill_words(depths, mask, albedo, with_depth, scratch, out, nullptr, nullptr);
    shade(out, shading, log_depth, color);
    return;
  }
  fill_words(depths, mask, albedo, fill_options, scratch, out, &shading, &color);
}

// The pyramid's level 0, checked against the mask: the kept pixels' depths.
const Image<float>& level0_depths(const DepthPyramid& pyramid, const OcclusionMask& mask) {
  if (pyramid.levels() < 1 || pyramid.z[0].width != mask.code.width || pyramid.z[0].height != mask.code.height)
    fail_usage("fill: the depth pyramid's level 0 (" +
               (pyramid.levels() < 1 ? std::string("none")
                                     : std::to_string(pyramid.z[0].width) + "x" + std::to_string(pyramid.z[0].height)) +
               ") is not the occlusion mask's size (" + std::to_string(mask.code.width) + "x" +
               std::to_string(mask.code.height) + ")");
  return pyramid.z[0];
}

}  // namespace

void fill(const PointImage& points, const OcclusionMask& mask, const PixelAlbedo& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out) {
  fill_words(points.depth, mask, albedo, options, scratch, out, nullptr, nullptr);
}

void fill(const DepthPyramid& pyramid, const OcclusionMask& mask, const PixelAlbedo& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out) {
  fill_words(level0_depths(pyramid, mask), mask, albedo, options, scratch, out, nullptr, nullptr);
}

void fill_and_shade(const PointImage& points, const OcclusionMask& mask, const PixelAlbedo& albedo,
                    const FillOptions& fill_options, const ShadeOptions& shading, FillScratch& scratch,
                    Image<float>& log_depth, FilledImage& out, Image<Rgb8>& color) {
  fill_and_shade_words(points.depth, mask, albedo, fill_options, shading, scratch, log_depth, out, color);
}

void fill_and_shade(const DepthPyramid& pyramid, const OcclusionMask& mask, const PixelAlbedo& albedo,
                    const FillOptions& fill_options, const ShadeOptions& shading, FillScratch& scratch,
                    Image<float>& log_depth, FilledImage& out, Image<Rgb8>& color) {
  fill_and_shade_words(level0_depths(pyramid, mask), mask, albedo, fill_options, shading, scratch, log_depth, out,
                       color);
}

}  // namespace ssvis
