// The occlusion test of a row, S::n pixels at a time, one per lane, one
// sector at a time; included by occlusion.cpp once per width through
// at_each_width.inl (`S`: the width, from lanes.hpp). The lanes' rings come
// from three row loads and a permute per sector (a test of 8 sectors in a
// vector spent as much on building each pixel's ring as on the arithmetic).
//
// The verdicts are those of the per-pixel test (occluded_at, the portable
// build's), to the bit, but the kernel gets there by a filter:
// - Every lane runs occluded_at's operations in the same order (no
//   contraction), except for a neighbour's cosine d.e / sqrt(|d|^2) and the
//   direction e toward the eye it needs: e is -p rsqrt_approx(|p|^2), d.e
//   and |d|^2 are taken with fused multiply-adds (two each), and the cosine
//   estimated as d.e * rsqrt_approx(|d|^2), which costs a fraction of a
//   square root and a division. (BM_Occlusion/2 2.65-2.74 -> 2.33-2.51 ms
//   for the estimate; the fused d.e, in a driver alternating frame by frame,
//   the occlusion test 1.72 -> 1.56 ms and 1.73 -> 1.56; the fused |d|^2,
//   the same way, 3.04 -> 2.81 and 3.03 -> 2.81 in a slow minute; the
//   estimated e, 1.514 -> 1.468 and 1.521 -> 1.485.)
// - The estimated sum of the 8 sectors' openness is within `band` (below)
//   of the exact one. A lane whose estimate is farther than that from the
//   threshold has the exact test's verdict; the others are tested again by
//   occluded_at, one by one (OcclusionMask::tested_again: on the bench's
//   frames 0.3 tested pixels in ten thousand at 16 lanes and 2.0 at 8; on
//   lms400's, 1.5 and 8.2).
//
// The band, with u = 2^-24 and E = S::kRsqrtError. d = q - p is the same
// floats in both; e is the exact test's, e' the estimate's. Let t = d.e /
// |d| in reals, of those floats: |t| <= |e| <= 1 + 5u. e' is -p |p|^-1
// times (1 + 1.5u)(1 + E)(1 + u) in each component, e the same with (1 +
// 3.5u)(1 + u) (a square root and a division), so |e' - e| <= (E + 7u)(1 +
// 2^-20) |e|. Both paths' dot products differ from the real one of their
// own e by at most 3u (|d.x e.x| + |d.y e.y| + |d.z e.z|) <= 3u |d| |e|.
// Both paths' |d|^2 (the exact test's sums of products, the estimate's
// fused sums) are sums of three squares, each rounded at most three times:
// within a factor 1 + 3u of |d|^2, and of 1 + 4u counting the absolute
// error (at most 2^-150 a rounding) of a square or partial sum below the
// smallest normal float, for |d|^2 >= 2^-124. The exact test's square root
// and division round once each: its cosine is within 10u of t. The
// estimate's is within (E + 9u) |e'| + |e' - e| <= (2E + E^2 + 17u)(1 +
// 2^-20) of t (the dot product, |d|^2, E, the product's rounding, and e').
// So the two differ by at most r = (1 + 2^-20)(2E + E^2 + 27u). A sector's
// largest cosine (a max over the same candidates) differs by at most r too,
// its openness 1 - c by r + 4u, and the sum of 8 by 8 (r + 4u) + 14 * 8u
// (each path's 7 additions of partial sums below 8). band is twice that:
// 2.0e-3 at 16 lanes, 1.2e-2 at 8.
//
// Where |d|^2 could leave [2^-124, 2^124] the estimates are not trusted:
// the kernel returns the least and greatest depth it tested (zlo, zhi), and
// where those and the camera do not keep every |d|^2 in that range
// (estimates_hold in occlusion.cpp) estimate_occlusion runs the rows again
// with every tested pixel tested one by one (Test::estimates false). In the
// range, |d|^2 is never 0 (a cell's point is another pixel's), never
// denormal (where rsqrt_approx gives +inf on some CPUs and an estimate on
// others) and never near +inf (where the two paths' sums could round to
// either side of the largest float). An empty cell (+inf depth) gives both
// paths +inf or NaN in d and |d|^2: the exact test skips it (zq < inf), and
// the estimate is NaN or -inf, which max_where leaves out (cosines start at
// 0).

// No include guard: included once per width.

// Row `row` of a level from column c0, `count` lanes, where a group reaches
// past the level's edges: the cells outside it (rows above the top or below
// the bottom, columns before the first or past the last) read as `fill`,
// +inf for the depths, so that close() leaves them out as it does an empty
// cell, as the per-pixel test skips them. Column c0 may be -1, its lane never
// read (the address is formed as an integer: it may lie before the buffer).
[[gnu::always_inline]] inline S::F clipped_row(const Image<float>& img, int row, int c0, int count, float fill) {
  if (row < 0 || row >= img.height) return S::set1(fill);
  const S::M m = S::lanes(std::max(0, -c0), std::min(count, img.width - c0));
  const auto at = reinterpret_cast<uintptr_t>(img.data.data() + size_t(row) * size_t(img.width));
  return S::load_or(reinterpret_cast<const float*>(at + uintptr_t(intptr_t(c0) * intptr_t(sizeof(float)))), m,
                    S::set1(fill));
}

// Level k's picks of the lanes' cells from the row loads (see the level
// loop), for the levels where 2^k <= S::n: lane j's cell at column offset
// d (0..2 for dx -1..1) is (j >> k) + d.
constexpr int kTableLevels = std::countr_zero(unsigned(S::n));
constexpr auto kPicks = [] {
  std::array<std::array<std::array<uint32_t, S::n>, 3>, kTableLevels + 1> t{};
  for (int k = 1; k <= kTableLevels; ++k)
    for (int d = 0; d < 3; ++d)
      for (int j = 0; j < S::n; ++j) t[size_t(k)][size_t(d)][size_t(j)] = uint32_t((j >> k) + d);
  return t;
}();

// `lv`: row y's levels (RowLevels). zlo and zhi take in the least and the
// greatest depth of the pixels tested (see the top); `again` counts the
// pixels tested again one by one.
void occlusion_row(const Test& t, int y, const RowLevels& lv, Image<uint8_t>& code, size_t& removed,
                   size_t& kept, float& zlo, float& zhi, size_t& again) {
  using F = S::F;
  using I = S::I;
  using M = S::M;
  constexpr int L = S::n;
  // At level k >= 1 the lanes' cells span (L - 1) >> k + 1 columns; with the
  // one either side they must fit a register.
  static_assert(L / 2 + 3 <= L);
  const DepthPyramid& pyr = t.pyr;
  const int W = t.z0.width;
  const I lane = S::iota();
  const F one = S::set1(1.0f), inf = S::set1(INFINITY), zero = S::set1(0.0f);
  // (See the top: E = kRsqrtError.)
  constexpr float u = 0x1p-24f, E = S::kRsqrtError, r = (1.0f + 0x1p-20f) * (2 * E + E * E + 27 * u);
  constexpr float band = 2 * (8 * (r + 4 * u) + 14 * 8 * u);
  F lo = inf, hi = zero;  // the tested depths' range (background is +inf; depths are > 0)
  // What the groups read, in locals: the stores of the codes (bytes, which
  // may alias anything) would have every one read again through t, lv and
  // the pyramid's vectors, and the counts kept in memory.
  const float* const z0 = t.z0.data.data();
  uint8_t* const codes = code.data.data();
  const int top = t.top;
  const float thr8 = t.thr8;
  const bool estimates = t.estimates;
  const uint8_t* const cells = lv.cells;
  const uint8_t* const pixels = lv.pixels;
  const int whole = lv.whole;
  struct Level {
    const float *z, *x, *y;
    int width, height;
  };
  std::array<Level, kMostPyramidLevels> level;
  for (int k = 0; k <= top; ++k) {
    const size_t i = size_t(k);
    level[i] = {pyr.z[i].data.data(), k ? pyr.point_x[i].data.data() : nullptr,
                k ? pyr.point_y[i].data.data() : nullptr, pyr.z[i].width, pyr.z[i].height};
  }
  // The y factors of this row's points and of the rows above and below, as
  // position_of computes them (scalar operations, the same bits), and the
  // columns' x factors (Test::colx): a level-0 point is then one
  // multiplication per coordinate.
  const float* const colx = t.colx;
  const F rowf[3] = {S::set1((float(y - 1) - t.pcy) * t.ify), S::set1((float(y) - t.pcy) * t.ify),
                     S::set1((float(y + 1) - t.pcy) * t.ify)};
  size_t nremoved = 0, nkept = 0, nagain = 0;
  for (int x0 = 0; x0 < W; x0 += L) {
    const int n = std::min(L, W - x0);
    const size_t i0 = size_t(y) * size_t(W) + size_t(x0);
    const F z = S::load(z0 + i0, n);
    const M tested = S::lt(S::first(n), z, inf);  // not background
    if (!S::bits(tested)) {  // all background
      // (A store of zeros, not a memset: a call a group of 16, with its
      // variable length, took 4% of the samples on a scan's frames.)
      static_assert(kMaskEmpty == 0);
      S::store_u8(codes + i0, n, S::first(0), S::first(0), 0, 0);
      continue;
    }
    lo = S::min_where(lo, tested, z);
    hi = S::max_where(hi, tested, z);
    // Where the row's levels are its cells' (each spanning whole groups),
    // every lane's level is the group's: no reduction, no test per level.
    const int uniform = whole ? std::min<int>(cells[x0 / whole], top) : -1;
    const I l = whole ? S::set1i(uniform) : S::mini(S::load_u8(pixels + x0, n), S::set1i(top));
    const int lmax = whole ? uniform : S::max_where(tested, l);
    // Each lane's point and direction toward the eye.
    const F px = S::mul(S::load(colx + x0), z);
    const F py = S::mul(rowf[1], z);
    const F pz = z;
    const F il = S::rsqrt_approx(S::add(S::add(S::mul(px, px), S::mul(py, py)), S::mul(pz, pz)));
    const F ex = S::mul(S::neg(px), il), ey = S::mul(S::neg(py), il), ez = S::mul(S::neg(pz), il);
    // Each sector's largest d.e / |d| so far, from 0: 1 minus it is its
    // smallest openness (1 - a, rounded, falls as a grows, so the same bits;
    // a NaN leaves it as it is, as min_where does).
    F cosine[8];
    for (F& s : cosine) s = zero;
    // One sector's cell (its point qx, qy, zq) for the lanes in `active`:
    // an empty cell or the same point leaves the sector as it is. An empty
    // cell needs no test of its own: its depth is +inf, so d.z is +inf,
    // d.e is -inf or NaN (e.z < 0) and |d|^2 +inf or NaN, and the estimate
    // is NaN, which max_where leaves out, as the per-pixel test's zq < inf
    // does. The same point (|d|^2 = 0) needs none either (see the top).
    auto close = [&](int s, F qx, F qy, F zq, M active) {
      const F dx = S::sub(qx, px);
      const F dy = S::sub(qy, py);
      const F dz = S::sub(zq, pz);
      const F d2 = S::fma(dx, dx, S::fma(dy, dy, S::mul(dz, dz)));
      const F dot = S::fma(dx, ex, S::fma(dy, ey, S::mul(dz, ez)));
      cosine[s] = S::max_where(cosine[s], active, S::mul(dot, S::rsqrt_approx(d2)));
    };
    // The sector loops below are unrolled (left to itself, GCC kept them as
    // loops, with the 8 sectors in memory and the offsets loaded from
    // tables: BM_Occlusion/2 4.3 -> 3.55 ms at 16 lanes, 7.8 -> 6.2 at 8).
    for (int k = 0; k <= lmax; ++k) {
      const M active = whole ? tested : S::both(tested, S::ge(l, S::set1i(k)));
      const Level& at = level[size_t(k)];
      const Image<float>& zk = pyr.z[size_t(k)];  // (for the clipped loads along the edges)
      const size_t w = size_t(at.width);
      // Whether the group's cells and the ring around them lie inside the
      // level (every group but those along the image's edges).
      const int cy = y >> k;
      const bool inside = cy >= 1 && cy + 1 < at.height && (x0 >> k) >= 1 && ((x0 + n - 1) >> k) + 1 < at.width;
      if (k == 0) {  // the neighbours' pixels: 8 loads, positions rebuilt from the coordinates
#pragma GCC unroll 8
        for (int s = 0; s < 8; ++s) {
          const F zq = inside ? S::load(at.z + size_t(y + kDy[s]) * w + size_t(x0 + kDx[s]))
                              : clipped_row(zk, y + kDy[s], x0 + kDx[s], L, INFINITY);
          close(s, S::mul(S::load(colx + x0 + kDx[s]), zq), S::mul(rowf[kDy[s] + 1], zq), zq, active);
        }
        continue;
      }
      // Lane j's cell is column (x0 + j) >> k, at most L / 2 columns from
      // the first lane's: one load of the columns from (x0 >> k) - 1 per row
      // covers every lane's three, and a permute picks each lane's.
      const int first = x0 >> k;
      // (For 2^k <= L, x0 being a multiple of L, the lanes' columns are
      // lane >> k, and their picks come from a table.)
      I pick[3];
      if (k <= kTableLevels) {
        for (int d = 0; d < 3; ++d) pick[d] = S::load(kPicks[size_t(k)][size_t(d)].data(), L);
      } else {
        const I col = S::subi(S::srli(S::addi(S::set1i(x0), lane), k), S::set1i(first));
        for (int d = 0; d < 3; ++d) pick[d] = S::addi(col, S::set1i(d));
      }
      const int span = ((x0 + n - 1) >> k) - first + 3;
      // The cells' points: x and y as the pyramid stores them.
      const float* xk = at.x;
      const float* yk = at.y;
      F xr[3], yr[3], zr[3];
      // (Unrolled, with the choice in each load: with a branch around the
      // loads GCC kept the rows in memory, BM_Occlusion/2 2.25 -> 2.6 ms.)
#pragma GCC unroll 3
      for (int r = 0; r < 3; ++r) {
        const int row = cy - 1 + r;
        const size_t o = size_t(row) * w + size_t(first - 1);
        xr[r] = inside ? S::load(xk + o, span) : clipped_row(pyr.point_x[size_t(k)], row, first - 1, span, 0.0f);
        yr[r] = inside ? S::load(yk + o, span) : clipped_row(pyr.point_y[size_t(k)], row, first - 1, span, 0.0f);
        zr[r] = inside ? S::load(at.z + o, span) : clipped_row(zk, row, first - 1, span, INFINITY);
      }
#pragma GCC unroll 8
      for (int s = 0; s < 8; ++s) {
        const I at_dx = pick[kDx[s] + 1];
        close(s, S::permute(xr[kDy[s] + 1], at_dx), S::permute(yr[kDy[s] + 1], at_dx),
              S::permute(zr[kDy[s] + 1], at_dx), active);
      }
    }
    F open[8];
    for (int s = 0; s < 8; ++s) open[s] = S::sub(one, cosine[s]);
    const F sum = S::sum8(open);
    const M occluded = S::lt(tested, sum, S::set1(thr8));
    uint8_t* out = codes + i0;
    S::store_u8(out, n, tested, occluded, kMaskRemoved, kMaskKept);  // 0: kMaskEmpty
    const unsigned verdict = S::bits(occluded);
    nremoved += size_t(std::popcount(verdict));
    nkept += size_t(std::popcount(S::bits(S::but(tested, occluded))));
    // The lanes within the band of the threshold, or whose sum is -inf or
    // NaN, tested again.
    // (Every lane where the estimates are not trusted: see the top.)
    const unsigned sure = !estimates ? 0u
                          : S::bits(S::gt(tested, sum, S::set1(thr8 + band))) |
                                S::bits(S::both(S::lt(tested, sum, S::set1(thr8 - band)), S::gt(sum, S::neg(inf))));
    const unsigned unsure = S::bits(tested) & ~sure;
    nagain += size_t(std::popcount(unsure));
    for (unsigned left = unsure; left; left &= left - 1) {
      const int j = std::countr_zero(left);
      const bool exact = occluded_again(t, x0 + j, y, lv);
      if (exact == bool(verdict >> j & 1)) continue;
      out[j] = exact ? kMaskRemoved : kMaskKept;
      nremoved += exact ? 1 : size_t(-1);
      nkept += exact ? size_t(-1) : 1;
    }
  }
  removed += nremoved, kept += nkept, again += nagain;
  zlo = std::min(zlo, S::reduce_min(lo));
  zhi = std::max(zhi, S::reduce_max(hi));
}

