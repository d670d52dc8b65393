// The density grid's cells, S::n columns at a time; included by level_map.cpp
// once per width through at_each_width.inl (`S`: the width, from lanes.hpp).
// No include guard: included once per width.

// The nearest depth of a cell (columns x0..x1-1 of rows y0..y1-1; +inf when
// it has no point) and its count of front points (depth - zmin < e): lane j
// keeps the minimum of its columns over the rows, reduced once at the end (a
// minimum of the same values: the same float), where the per-row loops
// reduce once a row.
[[gnu::always_inline]] inline void cell_stats(const PointImage& points, int x0, int x1, int y0, int y1,
                                              bool relative, float e_scale, float e_fixed, float& zmin_out,
                                              uint32_t& count_out) {
  using F = S::F;
  using M = S::M;
  const int W = points.depth.width;
  const F inf = S::set1(INFINITY);
  const S::I none = S::set1i(int32_t(kNoPoint));
  const uint32_t* index = points.index.data.data();
  const float* depth = points.depth.data.data();
  F zmin = inf;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; x += S::n) {
      // Masked loads (nothing here reads back a masked store): at 16 lanes
      // measured faster than plain ones for whole vectors.
      const M m = S::first(x1 - x);
      const size_t i = size_t(y) * size_t(W) + size_t(x);
      const M has = S::ne(m, S::load(index + i, m), none);
      zmin = S::min_where(zmin, has, S::load(depth + i, has));
    }
  const float z = S::reduce_min(zmin);
  zmin_out = z;
  if (z == INFINITY) return;
  const float e = relative ? e_scale * z : e_fixed;
  const F vz = S::set1(z), ve = S::set1(e);
  uint32_t count = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; x += S::n) {
      const M m = S::first(x1 - x);
      const size_t i = size_t(y) * size_t(W) + size_t(x);
      const M has = S::ne(m, S::load(index + i, m), none);
      const F d = S::sub(S::load(depth + i, has), vz);
      count += uint32_t(std::popcount(S::bits(S::lt(has, d, ve))));
    }
  count_out = count;
}

// The cells of grid row cy (c x c pixels): done(cx, zmin, count) for each
// cell with a point. A row of cells a call: called once per cell from the
// AVX2 code, the 16-lane code ran slower.
template <class Done>
void cell_row(const PointImage& points, int c, int cy, bool relative, float e_scale, float e_fixed, Done& done) {
  const int W = points.depth.width, H = points.depth.height;
  const int y0 = cy * c, y1 = std::min(H, y0 + c);
  for (int cx = 0, x0 = 0; x0 < W; ++cx, x0 += c) {
    float zmin = INFINITY;
    uint32_t count = 0;
    cell_stats(points, x0, std::min(W, x0 + c), y0, y1, relative, e_scale, e_fixed, zmin, count);
    if (zmin < INFINITY) done(cx, zmin, count);
  }
}
