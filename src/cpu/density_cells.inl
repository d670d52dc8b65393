// The density grid's cells, S::n columns at a time; included by level_map.cpp
// once per width through at_each_width.inl (`S`: the width, from lanes.hpp).
// No include guard: included once per width.

// The nearest depth of a cell (columns x0..x1-1 of rows y0..y1-1 of level 0
// of the pyramid, +inf where no point; +inf when it has none) and its count
// of front points (depth - zmin < e, false for +inf): lane j keeps the
// minimum of its columns over the rows, reduced once at the end (a minimum
// of the same values: the same float), where the per-row loops reduce once
// a row.
// `known`: the cell's nearest depth where the pyramid has it (a texel whose
// block is the cell: the same float, a minimum of the same values), else
// NaN, and it is taken here.
[[gnu::always_inline]] inline void cell_stats(const Image<float>& z0, int x0, int x1, int y0, int y1, bool relative,
                                              float e_scale, float e_fixed, float known, float& zmin_out,
                                              uint32_t& count_out) {
  using F = S::F;
  using M = S::M;
  const int W = z0.width;
  const float* depth = z0.data.data();
  float z = known;
  if (std::isnan(known)) {
    F zmin = S::set1(INFINITY);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; x += S::n) {
        // Masked loads (nothing here reads back a masked store): at 16 lanes
        // measured faster than plain ones for whole vectors. Lanes past x1
        // load as 0, which the masks leave out.
        const M m = S::first(x1 - x);
        zmin = S::min_where(zmin, m, S::load(depth + size_t(y) * size_t(W) + size_t(x), m));
      }
    z = S::reduce_min(zmin);
  }
  zmin_out = z;
  if (z == INFINITY) return;
  const float e = relative ? e_scale * z : e_fixed;
  const F vz = S::set1(z), ve = S::set1(e);
  uint32_t count = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; x += S::n) {
      const M m = S::first(x1 - x);
      const F d = S::sub(S::load(depth + size_t(y) * size_t(W) + size_t(x), m), vz);
      count += uint32_t(std::popcount(S::bits(S::lt(m, d, ve))));
    }
  count_out = count;
}

// The cells of grid row cy (c x c pixels): done(cx, zmin, count) for each
// cell with a point. `zc`: the pyramid level whose texels are the cells
// (c a power of 2), or null. A row of cells a call: called once per cell
// from the AVX2 code, the 16-lane code ran slower.
template <class Done>
void cell_row(const Image<float>& z0, const Image<float>* zc, int c, int cy, bool relative, float e_scale,
              float e_fixed, Done& done) {
  const int W = z0.width, H = z0.height;
  const int y0 = cy * c, y1 = std::min(H, y0 + c);
  const float* known = zc ? &zc->at(0, cy) : nullptr;
  for (int cx = 0, x0 = 0; x0 < W; ++cx, x0 += c) {
    if (known && known[cx] == INFINITY) continue;  // no point in the cell
    float zmin = INFINITY;
    uint32_t count = 0;
    cell_stats(z0, x0, std::min(W, x0 + c), y0, y1, relative, e_scale, e_fixed, known ? known[cx] : NAN, zmin,
               count);
    if (zmin < INFINITY) done(cx, zmin, count);
  }
}
