// The albedo words and the rows without lighting, S::n pixels at a time;
// included by shade.cpp once per width through at_each_width.inl (`S`: the
// width, from lanes.hpp). No include guard: included once per width.

// pixel_albedo's words for the n pixels from `index`: the colors, or the
// intensities mapped as there (std::clamp's comparisons, so the same bits),
// a gather instruction per S::n pixels; 0 for pixels with no point (never
// read). The whole loop in here: called once per 16 pixels from the AVX2
// code, the 16-lane gather ran at half the speed.
void albedo_words(const uint32_t* index, int64_t n, const void* base, bool color, float imin, float iscale,
                  uint32_t* word) {
#pragma omp parallel for schedule(static)
  for (int64_t i0 = 0; i0 < n; i0 += S::n) {
    const int m = int(std::min<int64_t>(S::n, n - i0));
    const S::I idx = S::load(index + i0, m);
    const S::M has = S::ne(S::first(m), idx, S::set1i(int32_t(kNoPoint)));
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

// A row without lighting, S::n pixels at a time: to8(bg (1 - w) + a w) per
// channel as the per-pixel loop computes it (the same operations, so the
// same bytes), the background where w is not above 0.
void shade_row(const float* weight, const Vec3f* color, const float bg[3], Rgb8 background, int W, Rgb8* out) {
  const float* c = &color->x;
  const int32_t bgc[3] = {background.r, background.g, background.b};
  const S::F zero = S::set1(0.0f);
  for (int x0 = 0; x0 < W; x0 += S::n) {
    const int n = std::min(S::n, W - x0);
    const S::F w = S::load(weight + x0, n);
    const S::M lit = S::gt(S::first(n), w, zero);
    S::F a[3];
    S::load3(c + 3 * size_t(x0), n, a);
    const S::F one_minus_w = S::sub(S::set1(1.0f), w);
    S::I q[3];
    for (int ch = 0; ch < 3; ++ch) {
      const S::F mixed = S::add(S::mul(S::set1(bg[ch]), one_minus_w), S::mul(a[ch], w));
      // to8: clamp(v x 255 + 0.5, 0, 255), truncated.
      const S::F t = S::add(S::mul(mixed, S::set1(255.0f)), S::set1(0.5f));
      const S::F clamped = S::min(S::max(t, zero), S::set1(255.0f));
      q[ch] = S::select(lit, S::truncate(clamped), S::set1i(bgc[ch]));
    }
    S::store3_u8(&out[x0].r, n, q);
  }
}
