// The shading of S::n pixels without lighting from their weight and albedo
// in registers: to8(bg (1 - w) + a k w) per channel (a w without lighting,
// k null), the same operations as the per-pixel loop in shade.cpp (so the
// same bytes), the background where w is not above 0; into out[0 .. n - 1].
// Included by shade_rows.inl (the shading's rows) and fill_rows.inl (the fill
// that shades in its registers) once per width; no include guard.
//
// With `kept`, the lanes of *kept take bytes 0, 1, 2 of their color word in
// `words` (its r g b), whatever their w and a: they stand for pixels of
// weight 1 whose albedo is the word's color decoded, c / 255
// (decode_albedo), which would mix to to8(bg 0 + (c / 255) 1) = c for every
// byte c and every finite bg (bg 0 and the sum exact, (c / 255) 255 within
// 2^-15 of c; Fill.KeptColorsShadeToTheirBytes checks every byte): the
// same bytes without the decode and the mix.
[[gnu::always_inline]] inline void mix_lanes(S::F w, const S::F a[3], const float bg[3], const int32_t bgc[3],
                                             int n, const S::F* k, Rgb8* out, const S::M* kept = nullptr,
                                             S::I words = S::set1i(0)) {
  const S::F zero = S::set1(0.0f);
  const S::M lit = S::gt(S::first(n), w, zero);
  const S::F one_minus_w = S::sub(S::set1(1.0f), w);
  S::I q[3];
  for (int ch = 0; ch < 3; ++ch) {
    const S::F ak = k ? S::mul(a[ch], *k) : a[ch];
    const S::F mixed = S::add(S::mul(S::set1(bg[ch]), one_minus_w), S::mul(ak, w));
    // to8: clamp(v x 255 + 0.5, 0, 255), truncated.
    const S::F t = S::add(S::mul(mixed, S::set1(255.0f)), S::set1(0.5f));
    const S::F clamped = S::min(S::max(t, zero), S::set1(255.0f));
    q[ch] = S::select(lit, S::truncate(clamped), S::set1i(bgc[ch]));
  }
  const S::I rgb = S::rgb_word(q);
  S::store_rgb_words(&out->r, n, kept ? S::select(*kept, words, rgb) : rgb);
}

// Pixels x0 .. x0 + n - 1 of a row, from its weights and its r g b floats
// (rgb: 3 a pixel, from column 0).
[[gnu::always_inline]] inline void mix_row(const float* weight, const float* rgb, const float bg[3],
                                           const int32_t bgc[3], int x0, int n, const S::F* k, Rgb8* out) {
  S::F a[3];
  S::load3(rgb + 3 * size_t(x0), n, a);
  mix_lanes(S::load(weight + x0, n), a, bg, bgc, n, k, out + x0);
}
