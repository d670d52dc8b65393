// The albedo words, the rows without lighting, and the log depths and rows
// of eye-dome lighting, S::n pixels at a time; included by shade.cpp once per width through at_each_width.inl (`S`: the
// width, from lanes.hpp). No include guard: included once per width.

// pixel_albedo's words for the n pixels from `index`: the colors, or the
// intensities mapped as there (std::clamp's comparisons, so the same bits),
// a gather instruction per S::n pixels. Pixels with no point are never
// read: 0, or left as they were where a whole vector has none (sparse
// scans' background). The whole loop in here: called once per 16 pixels
// from the AVX2 code, the 16-lane gather ran at half the speed.
void albedo_words(const uint32_t* index, int64_t n, const void* base, bool color, float imin, float iscale,
                  uint32_t* word) {
  StealSegments steal((n + S::n - 1) / S::n, 1024);  // chunks of 1024 vectors
#pragma omp parallel num_threads(steal.threads())
  for (StealRange r(steal); r.next();)
    for (int64_t i0 = r.begin * S::n; i0 < std::min(n, r.end * S::n); i0 += S::n) {
      const int m = int(std::min<int64_t>(S::n, n - i0));
      const S::I idx = S::load(index + i0, m);
      const S::M has = S::ne(S::first(m), idx, S::set1i(int32_t(kNoPoint)));
      if (!S::bits(has)) continue;  // no point: nothing to gather, nothing that is read
      const S::I v = S::gather(base, idx, has);
      if (color) {
        S::store(word + i0, m, v);
        continue;
      }
      const S::F g = S::mul(S::sub(S::as_float(v), S::set1(imin)), S::set1(iscale));
      const S::F one = S::set1(1.0f), zero = S::set1(0.0f);
      S::F c = S::select(S::lt(one, g), one, g);        // 1 < g ? 1 : g
      c = S::select(S::lt(g, zero), zero, c);           // g < 0 ? 0 : that
      c = S::select(has, c, zero);
      S::store(reinterpret_cast<float*>(word + i0), m, c);
    }
}

#include "mix_lanes.inl"

// A row without lighting, S::n pixels at a time.
void shade_row(const float* weight, const Vec3f* color, const float bg[3], Rgb8 background, int W, Rgb8* out) {
  const int32_t bgc[3] = {background.r, background.g, background.b};
  for (int x0 = 0; x0 < W; x0 += S::n)
    mix_row(weight, &color->x, bg, bgc, x0, std::min(S::n, W - x0), nullptr, out);
}

// edl_log2 and edl_shadow lane by lane: the same operations in the same
// order (see shade.cpp).
S::F log2_lanes(S::F z) {
  z = S::max(z, S::set1(FLT_MIN));  // z > FLT_MIN ? z : FLT_MIN
  const S::I b = S::as_int(z);
  S::F m = S::as_float(S::ori(S::andi(b, S::set1i(0x007fffff)), S::set1i(0x3f800000)));
  S::I e = S::subi(S::srli(b, 23), S::set1i(127));
  const S::M big = S::gt(m, S::set1(kSqrt2));
  m = S::select(big, S::mul(m, S::set1(0.5f)), m);
  e = S::select(big, S::addi(e, S::set1i(1)), e);
  const S::F one = S::set1(1.0f);
  const S::F t = S::div(S::sub(m, one), S::add(m, one)), s = S::mul(t, t);
  S::F q = S::set1(kLog2Terms[4]);
  for (int j = 3; j >= 0; --j) q = S::add(S::set1(kLog2Terms[j]), S::mul(s, q));
  return S::add(S::to_float(e), S::mul(t, q));
}
S::F shadow_lanes(S::F sum, float rate) {
  S::F y = S::mul(sum, S::set1(rate));
  y = S::select(S::gt(y, S::set1(-125.0f)), y, S::set1(-125.0f));
  y = S::select(S::lt(y, S::set1(0.0f)), y, S::set1(0.0f));
  const S::I n = S::truncate(S::sub(y, S::set1(0.5f)));
  const S::F f = S::sub(y, S::to_float(n));
  S::F p = S::set1(kExp2Terms[7]);
  for (int j = 6; j >= 0; --j) p = S::add(S::set1(kExp2Terms[j]), S::mul(f, p));
  return S::mul(p, S::as_float(S::slli(S::addi(n, S::set1i(127)), 23)));
}

// A row of log depths: edl_log2(z) where z > 0, NaN elsewhere.
void log2_row(const float* z, int W, float* l) {
  for (int x0 = 0; x0 < W; x0 += S::n) {
    const int n = std::min(S::n, W - x0);
    const S::F v = S::load(z + x0, n);
    const S::M filled = S::gt(v, S::set1(0.0f));
    // All unfilled (the background around an object): no logs to take.
    S::store(l + x0, n, S::bits(filled) ? S::select(filled, log2_lanes(v), S::set1(NAN)) : S::set1(NAN));
  }
}

// Pixels x0 .. x1 - 1 of a row with lighting, S::n at a time (x1 - x0 a
// multiple of S::n, and every neighbour r pixels left and right inside the
// row): the per-pixel loop's sum over the sectors, in its order, the sectors
// of a row outside the image (null) left out as there.
void shade_row_edl(const float* weight, const Vec3f* color, const float* const lrow[3], int r, float rate,
                   const float bg[3], Rgb8 background, int x0, int x1, Rgb8* out) {
  const int32_t bgc[3] = {background.r, background.g, background.b};
  const int dx[8] = {-r, 0, r, r, r, 0, -r, -r};
  const S::F zero = S::set1(0.0f);
  const S::I bgq[3] = {S::set1i(bgc[0]), S::set1i(bgc[1]), S::set1i(bgc[2])};
  for (int x = x0; x < x1; x += S::n) {
    if (!S::bits(S::gt(S::load(weight + x), zero))) {  // all background
      S::store3_u8(&out[x].r, S::n, bgq);
      continue;
    }
    const S::F lz = S::load(lrow[1] + x);
    S::F sum = zero;
    for (int s = 0; s < 8; ++s) {
      const float* row = lrow[kEdlRow[s]];
      if (!row) continue;
      const S::F d = S::sub(lz, S::load(row + x + dx[s]));
      sum = S::add(sum, S::select(S::gt(d, zero), d, zero));  // NaN (unfilled): 0
    }
    const S::F k = shadow_lanes(sum, rate);
    mix_row(weight, &color->x, bg, bgc, x, S::n, &k, out);
  }
}
