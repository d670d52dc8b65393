// The fill's passes S::n texels or pixels at a time (level 1 of the pull, the
// higher pull levels and the push, the level-0 pass); included by fill.cpp
// once per width through at_each_width.inl (`S`: the width, from lanes.hpp).
// Each lane runs the per-texel or per-pixel path's operations in the same
// order (no contraction), so the same bits. No include guard: included once
// per width.

#include "mix_lanes.inl"

// Albedo words (kind Color or Intensity) or the gray, per lane, as the
// per-pixel decoders give them: red(c) / 255.0f is int to float, then the
// one rounded division.
inline void decode_albedo(WideAlbedo::Kind kind, S::I word, S::F out[3]) {
  switch (kind) {
    case WideAlbedo::Color:
      for (int ch = 0; ch < 3; ++ch)
        out[ch] = S::div(S::to_float(S::andi(S::srli(word, 8 * ch), S::set1i(0xff))), S::set1(255.0f));
      break;
    case WideAlbedo::Intensity: out[0] = out[1] = out[2] = S::as_float(word); break;
    default: out[0] = out[1] = out[2] = S::set1(0.8f); break;
  }
}

// Level 1 of the pull from the point image, for row y of level 1: S::n
// texels at a time, their 2 S::n children in each of two rows split into
// the even and odd columns. The per-texel path's sums in its order (child
// (0,0), (0,1), (1,0), (1,1); a child not kept adds nothing), so the same
// bits; children past the image's right or bottom edge read as not kept.
// `sparse`: test each group for children kept first (below).
template <bool sparse>
void pull1_row(const uint8_t* code, const float* depth, WideAlbedo albedo, int W, int H, int y, float* pw,
               float* pv) {
  using F = S::F;
  using I = S::I;
  constexpr int L = S::n;
  const int w = (W + 1) / 2;
  const F one = S::set1(1.0f), zero = S::set1(0.0f);
  const bool words = albedo.kind == WideAlbedo::Color || albedo.kind == WideAlbedo::Intensity;
  for (int x0 = 0; x0 < w; x0 += L) {
    const int n = std::min(L, w - x0), children = std::min(2 * L, W - 2 * x0);
    if constexpr (sparse) {
      // No child kept (most of the image around a scan): every sum is 0,
      // and so is what is stored below. Of the codes only kept has bit 0
      // set. (With the same for the higher levels, pull_row: on the bench
      // path of table_scene_lms400.pcd, where 85% of the pixels are
      // background, the fill 2.72 -> 2.55 ms in a driver alternating the
      // two frame by frame.) Only for a sparse image (fill_impl): on the
      // room's frames, which have few such groups, the test cost 0.1 ms of
      // the fill, and so did its mere presence in the function, unrun (2.43
      // -> 2.54 and 2.54 -> 2.66 ms, the old and the new library in one
      // driver; as a template argument, the same as without).
      static_assert((kMaskKept & 1) && !(kMaskRemoved & 1) && !(kMaskEmpty & 1));
      const size_t i = size_t(2 * y) * size_t(W) + size_t(2 * x0);
      I bits = S::load_u8_pairs(code + i, children);
      if (2 * y + 1 < H) bits = S::ori(bits, S::load_u8_pairs(code + i + size_t(W), children));
      if (S::bits(S::eq(S::first(L), S::andi(bits, S::set1i(0x0101)), S::set1i(0))) == S::bits(S::first(L))) {
        const size_t j = size_t(y) * size_t(w) + size_t(x0);
        const F none[4] = {zero, zero, zero, zero};
        S::store(pw + j, n, zero);
        S::store4(pv + 4 * j, n, none);
        continue;
      }
    }
    F sw = zero;
    F acc[4] = {zero, zero, zero, zero};
    for (int dy = 0; dy < 2 && 2 * y + dy < H; ++dy) {
      const size_t i = size_t(2 * y + dy) * size_t(W) + size_t(2 * x0);
      // Byte pairs (even | odd << 8); bytes past the edge load as 0 (empty).
      const I pair = S::load_u8_pairs(code + i, children);
      // (No depths, null: the texels' z is then 0, for a fill that stores no depth.)
      const F za = depth ? S::load(depth + i, children) : zero;
      const F zb = depth ? S::load(depth + i + L, children - L) : zero;
      I wa = S::set1i(0), wb = wa;
      if (words) {
        wa = S::load(albedo.word + i, children);
        wb = S::load(albedo.word + i + L, children - L);
      }
      for (int dx = 0; dx < 2; ++dx) {
        const I cc = dx == 0 ? S::andi(pair, S::set1i(0xff)) : S::srli(pair, 8);
        const S::M kept = S::eq(S::first(L), cc, S::set1i(kMaskKept));
        F a[3];
        decode_albedo(albedo.kind, S::deinterleave(wa, wb, dx), a);
        acc[0] = S::add_where(kept, acc[0], a[0]);
        acc[1] = S::add_where(kept, acc[1], a[1]);
        acc[2] = S::add_where(kept, acc[2], a[2]);
        acc[3] = S::add_where(kept, acc[3], S::deinterleave(za, zb, dx));
        sw = S::add_where(kept, sw, one);
      }
    }
    const S::M some = S::gt(S::first(L), sw, zero);
    for (F& a : acc) a = S::div_where(some, a, sw);
    const size_t j = size_t(y) * size_t(w) + size_t(x0);
    S::store(pw + j, n, S::min(sw, one));  // sw < 1 ? sw : 1
    S::store4(pv + 4 * j, n, acc);         // r, g, b, z per texel
  }
}

// Levels above 1 of the pull, and the push, S::n / 4 texels a register: a
// texel's r g b z in each group of 4 lanes, its weight broadcast there.

// Pull: row y of the level above the cw x ch level (weights cwt, values
// cvt); children past the right or bottom edge load as weight 0. `sparse`:
// test each group for children with weight first.
template <bool sparse>
void pull_row(const float* cwt, const float* cvt, int cw, int ch, int y, float* pw, float* pv) {
  using F = S::F;
  using I = S::I;
  constexpr int T = S::n / 4;
  const int w = (cw + 1) / 2;
  const I lane = S::iota(), t = S::srli(lane, 2), c = S::andi(lane, S::set1i(3));  // texel, channel
  // Texel t's children 2 t (dx = 0) and 2 t + 1: their weights' index in
  // the row's, their values' in the row's 8 T.
  const I wi[2] = {S::slli(t, 1), S::addi(S::slli(t, 1), S::set1i(1))};
  const I vi[2] = {S::addi(S::slli(wi[0], 2), c), S::addi(S::slli(wi[1], 2), c)};
  const I lane0 = S::slli(lane, 2);  // lane j from lane 4 j: texel j's weight
  const F zero = S::set1(0.0f), one = S::set1(1.0f);
  for (int x0 = 0; x0 < w; x0 += T) {
    const int n = std::min(T, w - x0), children = std::min(2 * T, cw - 2 * x0);
    if constexpr (sparse) {
      // No child with weight (around a scan, most of the image): the sums
      // are 0, and so is what is stored below (the weights loaded again
      // below; see pull1_row).
      const size_t i = size_t(2 * y) * size_t(cw) + size_t(2 * x0);
      F wt = S::load(cwt + i, children);
      if (2 * y + 1 < ch) wt = S::max(wt, S::load(cwt + i + size_t(cw), children));
      if (!S::bits(S::gt(wt, zero))) {
        const size_t j = size_t(y) * size_t(w) + size_t(x0);
        S::store(pv + 4 * j, 4 * n, zero);
        S::store_quarter(pw + j, n, zero);
        continue;
      }
    }
    F acc = zero, sw = zero;
    for (int dy = 0; dy < 2 && 2 * y + dy < ch; ++dy) {
      const size_t i = size_t(2 * y + dy) * size_t(cw) + size_t(2 * x0);
      const F wt = S::load(cwt + i, children);
      const F a = S::load(cvt + 4 * i, 4 * children), b = S::load(cvt + 4 * i + S::n, 4 * children - S::n);
      for (int dx = 0; dx < 2; ++dx) {
        const F wc = S::permute(wt, wi[dx]);
        const S::M pos = S::gt(wc, zero);  // wc <= 0 adds nothing
        acc = S::add_where(pos, acc, S::mul(wc, S::pick2(a, b, vi[dx])));
        sw = S::add_where(pos, sw, wc);
      }
    }
    acc = S::div_where(S::gt(sw, zero), acc, sw);
    const size_t j = size_t(y) * size_t(w) + size_t(x0);
    S::store(pv + 4 * j, 4 * n, acc);
    // Plain stores where whole (a masked one does not forward to the loads
    // that read it back soon).
    S::store_quarter(pw + j, n, S::permute(S::min(sw, one), lane0));  // sw < 1 ? sw : 1
  }
}

// pull1_row and pull_row with `sparse` chosen at run time.
inline void pull1_row_at(bool sparse, const uint8_t* code, const float* depth, WideAlbedo albedo, int W, int H, int y,
                         float* pw, float* pv) {
  if (sparse)
    pull1_row<true>(code, depth, albedo, W, H, y, pw, pv);
  else
    pull1_row<false>(code, depth, albedo, W, H, y, pw, pv);
}
inline void pull_row_at(bool sparse, const float* cwt, const float* cvt, int cw, int ch, int y, float* pw, float* pv) {
  if (sparse)
    pull_row<true>(cwt, cvt, cw, ch, y, pw, pv);
  else
    pull_row<false>(cwt, cvt, cw, ch, y, pw, pv);
}

// Push: row y of level k (weights cwt, values cvt, w texels wide) from its
// parents on level k + 1 (pww x pwh). Groups of S::n / 4 texels whose four
// parents all lie inside (sb = 1) go together, the others through
// texel(x, y). `read` (level k's, or null: every texel): a texel where it
// is 0 is left as it is, as texel() leaves it.
// (`pruned`: read is not null; a template argument, since the test's mere
// presence slowed the kernels where it is not run, as in pull1_row.)
template <bool pruned, class Texel>
void push_row(const float* pwt, const float* pvt, int pww, int pwh, float* cwt, float* cvt, int w, int y,
              const uint8_t* read, Texel& texel) {
  using F = S::F;
  using I = S::I;
  constexpr int T = S::n / 4;
  // The parents of a group lie within T / 2 + 2 columns, their r g b z
  // within two registers.
  static_assert(4 * (T / 2 + 2) <= 2 * S::n);
  const int py = y >> 1, qy = (y & 1) ? py + 1 : py - 1;
  const bool rows_inside = qy >= 0 && qy < pwh;
  // Texel t of a group (x0 even): parents px = x0 / 2 + (t >> 1) and
  // qx = px -+ 1 (t even: -); relative to x0 / 2 - 1, columns 1 + (t >> 1)
  // and that -+ 1.
  const I lane = S::iota(), t = S::srli(lane, 2), c = S::andi(lane, S::set1i(3));
  const I pc = S::addi(S::srli(t, 1), S::set1i(1));
  const I qc = S::addi(pc, S::subi(S::slli(S::andi(t, S::set1i(1)), 1), S::set1i(1)));
  const I col[2] = {pc, qc}, at[2] = {S::addi(S::slli(pc, 2), c), S::addi(S::slli(qc, 2), c)};
  const I lane0 = S::slli(lane, 2);  // lane j from lane 4 j
  const F zero = S::set1(0.0f), one = S::set1(1.0f);
  for (int x0 = 0; x0 < w; x0 += T) {
    // S::n texels (S::n / T groups) of weight 1 or more: every group below
    // and texel() leave them as they are. One load and test for them, not
    // one a group (on the room's level 1, most texels: in the groups' test,
    // a masked load of T weights, 13% of the push's samples).
    if (x0 % S::n == 0 && x0 + S::n <= w && !S::bits(S::nge(S::load(cwt + size_t(y) * size_t(w) + size_t(x0)), one))) {
      x0 += S::n - T;
      continue;
    }
    const int n = std::min(T, w - x0), base = (x0 >> 1) - 1, last = (x0 + n) >> 1;  // parent columns
    // The group's texels' `read` (0 past the last): none read, nothing to do.
    static_assert(T <= 4);
    uint8_t reads[4] = {0, 0, 0, 0};
    if constexpr (pruned) {
      const uint8_t* r = read + size_t(y) * size_t(w) + size_t(x0);
      // 64 texels none of which is read (around a scan, most of a level's
      // row): skipped with one test, not 64 / T.
      if (x0 + 64 <= w && zero_bytes<64>(r)) {
        x0 += 64 - T;
        continue;
      }
      if (n == T)
        std::memcpy(reads, r, T);  // (a copy of a fixed size: no call)
      else
        for (int i = 0; i < n; ++i) reads[i] = r[i];
      if (!(reads[0] | reads[1] | reads[2] | reads[3])) continue;
    }
    if (!rows_inside || base < 0 || last >= pww) {
      for (int x = x0; x < x0 + n; ++x) texel(x, y);
      continue;
    }
    // A group whose texels all have weight 1 keeps them as they are (most
    // of level 1's: in a driver alternating the two frame by frame, the
    // fill 2.07 -> 1.97 ms and 2.04 -> 1.97, the push's loads and
    // arithmetic skipped for 89% of the groups).
    const size_t k = size_t(y) * size_t(w) + size_t(x0);
    const F w0_raw = S::load(cwt + k, n);
    if (!S::bits(S::lt(S::first(n), w0_raw, one))) continue;
    const int cols = last - base + 1;
    F swb = zero, acc = zero;
    const float bw[2][2] = {{0.5625f, 0.1875f}, {0.1875f, 0.0625f}};  // 0.75 and 0.25, multiplied
    for (int j = 0; j < 2; ++j) {
      const size_t r = size_t(j == 0 ? py : qy) * size_t(pww) + size_t(base);
      const F wrow = S::load(pwt + r, cols);
      // The parents' values: one register at 16 lanes, two at 8.
      constexpr bool one_register = 4 * (T / 2 + 2) <= S::n;
      const F va = S::load(pvt + 4 * r, 4 * cols);
      const F vb = one_register ? zero : S::load(pvt + 4 * r + S::n, 4 * cols - S::n);
      for (int i = 0; i < 2; ++i) {
        const F wp = S::permute(wrow, col[i]);
        const F bwp = S::mul(S::set1(bw[j][i]), wp);
        const S::M pos = S::gt(wp, zero);  // wp <= 0 adds nothing
        const F v = one_register ? S::permute(va, at[i]) : S::pick2(va, vb, at[i]);
        acc = S::add_where(pos, acc, S::mul(bwp, v));
        swb = S::add_where(pos, swb, bwp);
      }
    }
    const F w0 = S::permute(w0_raw, t);
    const F v = S::load(cvt + 4 * k, 4 * n);
    S::M update = S::gt(S::lt(S::first(S::n), w0, one), swb, zero);
    if constexpr (pruned)
      update = S::both(update, S::ne(S::first(S::n), S::permute(S::load_u8(reads, 4), t), S::set1i(0)));
    // All four parents inside: sb = 1, and x / 1 is x exactly, so the
    // texel path's divisions by sb drop out.
    const F rest = S::sub(one, w0);
    const F total = S::add(w0, S::mul(rest, swb));
    const F pushed = S::div(S::add(S::mul(w0, v), S::mul(rest, acc)), total);
    S::store(cvt + 4 * k, 4 * n, S::select(update, pushed, v));
    S::store_quarter(cwt + k, n, S::permute(S::select(update, total, w0), lane0));
  }
}

// push_row, pruned where `read` is given.
template <class Texel>
void push_row_at(const float* pwt, const float* pvt, int pww, int pwh, float* cwt, float* cvt, int w, int y,
                 const uint8_t* read, Texel& texel) {
  if (read)
    push_row<true>(pwt, pvt, pww, pwh, cwt, cvt, w, y, read, texel);
  else
    push_row<false>(pwt, pvt, pww, pwh, cwt, cvt, w, y, read, texel);
}

// The bits set in each lane's low byte.
[[gnu::always_inline]] inline S::I popcount8(S::I v) {
  S::I b = S::subi(v, S::andi(S::srli(v, 1), S::set1i(0x55)));
  b = S::addi(S::andi(b, S::set1i(0x33)), S::andi(S::srli(b, 2), S::set1i(0x33)));
  return S::andi(S::addi(b, S::srli(b, 4)), S::set1i(0x0f));
}

// The level-0 pass for the S::n pixels of row y from x0 (a multiple of
// S::n), one per lane, on a row whose parents' rows lie inside level 1
// (fill_row). A lane whose parent column leaves level 1 (x = 0, and x = W - 1
// for an even W) is written from garbage here, to be written again pixel by
// pixel (fill_row_rest). With `shade`, the pixels are shaded from the
// registers into `shaded` (row y's, from column 0), and the weight and color
// are not stored.
// `open`: the row's level-1 cells include some near no point (c.open_rows;
// a template argument, as in push_row).
template <bool open>
[[gnu::always_inline]] inline void fill_group(const Level0& c, int x0, int y, int fy, float* weight, float* color,
                                              const Background* shade, Rgb8* shaded) {
  using F = S::F;
  using I = S::I;
  using M = S::M;
  constexpr int L = S::n;
  // The four parents of the group's pixels lie within L / 2 + 2 columns
  // from (x0 >> 1) - 1, their r g b z within three registers.
  static_assert(4 * (L / 2 + 2) <= 3 * L);
  const int n = std::min(L, c.W - x0);
  const int py = y >> 1, qy = (y & 1) ? py + 1 : py - 1;
  const M in_row = S::first(n);
  const size_t i0 = size_t(y) * size_t(c.W) + size_t(x0);
  const F one = S::set1(1.0f), zero = S::set1(0.0f);
  // Nothing kept and nothing pushed: depth, weight and color 0 (`background`
  // says which lanes are background).
  auto unfilled = [&](M background) __attribute__((always_inline)) {
    if (c.depth_out) S::store(c.depth_out + i0, n, zero);
    S::store_u8(c.background + i0, n, background, background, 1, 0);
    const F none[3] = {zero, zero, zero};
    if (shade) {
      // Weight 0: mix_lanes would give every lane the background's bytes.
      const I bytes[3] = {S::set1i(shade->bytes[0]), S::set1i(shade->bytes[1]), S::set1i(shade->bytes[2])};
      S::store3_u8(&shaded[x0].r, n, bytes);
    } else {
      S::store(weight + x0, n, zero);
      S::store3(color + 3 * size_t(x0), n, none);
    }
  };
  if constexpr (open) {
    // Level-1 cells none of which is near: their pixels are all background
    // (around a scan, most of the image; on the bench path of
    // table_scene_lms400.pcd the fill 2.15 -> 1.91 ms in a driver
    // alternating the two frame by frame). Rows without such a cell (most
    // rows of a room) skip the test.
    const int first = x0 >> 1, cells = ((x0 + n - 1) >> 1) - first + 1;
    const I near = S::load_u8(c.near1 + size_t(py) * size_t(c.nb1_width) + size_t(first), cells);
    if (!S::bits(S::ne(S::first(L), near, S::set1i(0)))) {
      unfilled(in_row);
      return;
    }
  }
  const I lane = S::iota();
  const I code = S::load_u8(c.code + i0, n);
  const M kept = S::eq(in_row, code, S::set1i(kMaskKept));
  const bool colors = c.albedo.kind == WideAlbedo::Color;  // (words then non-null)
  // Kept pixels: their point's depth and albedo.
  auto point_albedo = [&](F albedo[3]) {
    decode_albedo(c.albedo.kind, c.albedo.word ? S::load(c.albedo.word + i0, n) : S::set1i(0), albedo);
  };
  if (S::bits(kept) == S::bits(in_row)) {
    // Every pixel kept: what the selects below would give, without the
    // background test and the push (a fifth of the groups on the bench
    // path; in a driver alternating the two frame by frame, the fill 2.34
    // -> 2.26 ms and 2.36 -> 2.28).
    if (c.depth_out) S::store(c.depth_out + i0, n, S::load(c.depth + i0, n));
    S::store_u8(c.background + i0, n, kept, kept, 0, 0);
    if (shade && colors) {
      // Weight 1 and a color's albedo shade to the color's own bytes (see
      // mix_lanes): no decode, no mix.
      S::store_rgb_words(&shaded[x0].r, n, S::load(c.albedo.word + i0, n));
      return;
    }
    F rgb[3];
    point_albedo(rgb);
    if (shade) {
      mix_lanes(one, rgb, shade->c, shade->bytes, n, nullptr, shaded + x0);
    } else {
      S::store(weight + x0, n, one);
      S::store3(color + 3 * size_t(x0), n, rgb);
    }
    return;
  }

  // The background test (away from the borders: closed sectors fewer than
  // `sectors` of 8), for pixels with no point.
  M background = S::first(0);
  if (c.test_background) {
    const M empty = S::eq(in_row, code, S::set1i(0));
    I closed = S::load_u8(c.nb0 + i0, n);
    if (c.nb1) {
      // Lane j's level-1 cell is (x0 + j) >> 1 = (x0 >> 1) + (j >> 1).
      const int first = x0 >> 1, cells = ((x0 + n - 1) >> 1) - first + 1;
      const I row = S::load_u8(c.nb1 + size_t(py) * size_t(c.nb1_width) + size_t(first), cells);
      closed = S::ori(closed, S::permute(row, S::srli(lane, 1)));
    }
    if (fy == 0 && (x0 >> c.top) >= 1 && ((x0 + n - 1) >> c.top) < c.top_w - 1) {
      background = S::lt(empty, popcount8(closed), S::set1i(c.sectors));
    } else {
      // On the top level's first or last row or column, the sectors whose
      // cell there leaves the image do not count, and the share of the
      // rest is kept (the per-pixel test's table, decided[f][closed]):
      // 8 x closed inside < sectors x inside, exact in floats.
      const M all = S::first(L);
      const I tx = S::srli(S::addi(S::set1i(x0), lane), c.top);
      I inside = S::set1i(0xff & ((fy & 4) ? ~0x07 : 0xff) & ((fy & 8) ? ~0x70 : 0xff));
      inside = S::select(S::eq(all, tx, S::set1i(0)), S::andi(inside, S::set1i(~0xc1)), inside);
      inside = S::select(S::eq(all, tx, S::set1i(c.top_w - 1)), S::andi(inside, S::set1i(~0x1c)), inside);
      const F share = S::mul(S::set1(float(c.sectors)), S::to_float(popcount8(inside)));
      background = S::lt(empty, S::to_float(S::slli(popcount8(S::andi(closed, inside)), 3)), share);
    }
  }

  if (S::bits(background) == S::bits(in_row)) {
    // Every pixel background (none kept, none pushed): around a scan, the
    // band near its points whose cells are not open but whose pixels the
    // background test leaves unfilled. The push's weights are not needed.
    unfilled(background);
    return;
  }

  // The push from level 1's four parents (the interior rule, sb = 1):
  // columns px = x >> 1 and qx = px -+ 1 of rows py and qy, within the
  // texels from (x0 >> 1) - 1. Each texel's two rows first, for all the
  // lanes at once (b w v of row py plus that of row qy, b 3/4 and 1/4: the
  // weights to the r g b z elements by a permute of each of the three
  // registers), then each lane's two columns (3/4 of column px's, 1/4 of
  // qx's) by a pick per column and channel: 8 picks a group, where the
  // four parents one by one took 16 (gather_parents_level0 in fill.cpp
  // sums in this order too; BM_FillShade/0 1.93-1.95 -> 1.80-1.88 ms at
  // 16 lanes, 3.71 -> 3.42 at 8). At x0 = 0 the
  // texels are read from column 0 and lane 0's column -1 is garbage; at the
  // right edge the load stops at level 1's last column (those lanes are
  // written again by fill_row_rest).
  const int base = std::max((x0 >> 1) - 1, 0), shift = (x0 >> 1) - 1 - base;
  const int span = std::min((x0 + n) >> 1, c.pw_width - 1) - base + 1;
  const I cp = S::addi(S::srli(lane, 1), S::set1i(1 + shift));
  const I odd = S::andi(lane, S::set1i(1));
  const I cq = S::addi(cp, S::subi(S::addi(odd, odd), S::set1i(1)));
  const float* prow = c.pw + size_t(py) * size_t(c.pw_width) + size_t(base);
  const float* qrow = c.pw + size_t(qy) * size_t(c.pw_width) + size_t(base);
  const F wp = S::load(prow, span), wq = S::load(qrow, span);
  const F bp = S::mul(S::set1(0.75f), wp), bq = S::mul(S::set1(0.25f), wq);  // b w per texel
  const F cw = S::add(bp, bq);  // each texel's rows
  const F swb = S::add(S::mul(S::set1(0.75f), S::permute(cw, cp)), S::mul(S::set1(0.25f), S::permute(cw, cq)));
  const M pushed = S::gt(S::but(S::but(in_row, kept), background), swb, zero);
  if (!S::bits(kept) && !S::bits(pushed)) {
    // Nothing kept and nothing pushed (background, or no parent with
    // weight): the zeros the selects below would give.
    unfilled(background);
    return;
  }
  auto channel = [&](const F v[3], I col, int ch) { return S::pick3n(v, S::addi(S::slli(col, 2), S::set1i(ch))); };
  F vp[3], vq[3];
  S::load3n(c.pv + (size_t(py) * size_t(c.pw_width) + size_t(base)) * 4, 4 * span, vp);
  S::load3n(c.pv + (size_t(qy) * size_t(c.pw_width) + size_t(base)) * 4, 4 * span, vq);
  F rows[3];  // element e: texel e / 4's channel e % 4, its rows combined
  for (int k = 0; k < 3; ++k) {
    const I texel = S::srli(S::addi(lane, S::set1i(S::n * k)), 2);
    rows[k] = S::add(S::mul(S::permute(bp, texel), vp[k]), S::mul(S::permute(bq, texel), vq[k]));
  }
  F r[4];
  for (int ch = 0; ch < 4; ++ch) {
    const F a = S::add(S::mul(S::set1(0.75f), channel(rows, cp, ch)), S::mul(S::set1(0.25f), channel(rows, cq, ch)));
    r[ch] = S::select(pushed, S::div(a, swb), zero);  // (a / sb) / total with sb = 1, total = swb
  }

  const F w = S::select(kept, one, S::select(pushed, S::min(swb, one), zero));
  if (c.depth_out) S::store(c.depth_out + i0, n, S::select(kept, S::load(c.depth + i0, n), r[3]));
  S::store_u8(c.background + i0, n, background, background, 1, 0);
  if (shade && colors) {
    // The kept lanes' bytes from their color words (see mix_lanes), the
    // others from the push.
    mix_lanes(w, r, shade->c, shade->bytes, n, nullptr, shaded + x0, &kept, S::load(c.albedo.word + i0, n));
    return;
  }
  F albedo[3];
  point_albedo(albedo);
  F rgb[3];
  for (int ch = 0; ch < 3; ++ch) rgb[ch] = S::select(kept, albedo[ch], r[ch]);
  if (shade) {
    mix_lanes(w, rgb, shade->c, shade->bytes, n, nullptr, shaded + x0);
  } else {
    S::store(weight + x0, n, w);
    S::store3(color + 3 * size_t(x0), n, rgb);
  }
}

// Row y of the level-0 pass, in groups (fill_group), all but what it
// returns: kWholeRow where the parents' rows leave level 1 (nothing
// written), else kLeftPixel and kRightPixel for a lane at x = 0 or
// x = W - 1 whose parent column leaves level 1; the groups that hold those
// are left unshaded (weight and color in the row buffers). fill_row_rest
// does the rest. The pixel-by-pixel path is kept out of this function: with
// it inlined here the groups' code ran 15% slower (BM_Fill/7). A row a call:
// called once per group from the AVX2 code, the 16-lane code ran slower
// (see albedo_words).
constexpr unsigned kLeftPixel = 1, kRightPixel = 2, kWholeRow = 4;
template <bool open>
unsigned fill_row(const Level0& c, int y, int fy, float* weight, float* color, const Background* shade,
                  Rgb8* shaded) {
  const int py = y >> 1, qy = (y & 1) ? py + 1 : py - 1;
  if (qy < 0 || qy >= c.pw_height) return kWholeRow;
  unsigned rest = 0;
  constexpr int R = Background::kRun;  // pixels a run (below)
  static_assert(R % S::n == 0 && (R / 2) % 8 == 0);
  for (int x0 = 0; x0 < c.W; x0 += S::n) {
    const int last = std::min(x0 + S::n, c.W) - 1;
    const unsigned edge = (x0 == 0 ? kLeftPixel : 0u) |
                          ((last & 1) && (last >> 1) + 1 >= c.pw_width ? kRightPixel : 0u);
    if constexpr (open) {
      const uint8_t* near = c.near1 + size_t(py) * size_t(c.nb1_width) + size_t(x0 >> 1);
      // R pixels, none of whose level-1 cells is near (around a scan, most
      // of a row): what fill_group's groups would write (depth 0, background
      // 1, the background's bytes), in straight stores. Not at the row's
      // first or last group (the edge groups, below).
      if (shade && x0 > 0 && x0 % R == 0 && x0 + R < c.W) {
        if (zero_bytes<R / 2>(near)) {  // (a level-1 cell a pixel pair)
          const size_t i0 = size_t(y) * size_t(c.W) + size_t(x0);
          if (c.depth_out) std::memset(c.depth_out + i0, 0, R * sizeof(float));
          std::memset(c.background + i0, 1, R);
          std::memcpy(&shaded[x0].r, shade->run, sizeof shade->run);
          x0 += R - S::n;
          continue;
        }
      }
      // An edge group whose level-1 cells are all near no point is all
      // background, its edge pixel too (see s.near1 in fill_impl): the
      // group's own path writes it whole, shaded, and fill_row_rest has
      // nothing left to do there.
      if (edge) {
        bool none = true;
        for (int i = 0, cells = (last >> 1) - (x0 >> 1) + 1; i < cells; ++i) none &= near[i] == 0;
        if (none) {
          fill_group<open>(c, x0, y, fy, weight, color, shade, shaded);
          continue;
        }
      }
    }
    fill_group<open>(c, x0, y, fy, weight, color, edge ? nullptr : shade, shaded);
    rest |= edge;
  }
  return rest;
}

// What fill_row left of row y (`rest`): `pixel(x, y)` for those pixels
// (into `weight` and `color`), then, with `shade`, the groups that hold them
// shaded from there.
template <class Pixel>
void fill_row_rest(const Level0& c, int y, unsigned rest, float* weight, float* color, const Background* shade,
                   Rgb8* shaded, Pixel& pixel) {
  constexpr int L = S::n;
  if (rest & kWholeRow) {
    for (int x = 0; x < c.W; ++x) pixel(x, y);
    if (shade)
      for (int x0 = 0; x0 < c.W; x0 += L) mix_row(weight, color, shade->c, shade->bytes, x0, std::min(L, c.W - x0), nullptr, shaded);
    return;
  }
  const int last0 = (c.W - 1) / L * L;  // the last group's first pixel
  if (rest & kLeftPixel) pixel(0, y);
  if ((rest & kRightPixel) && c.W > 1) pixel(c.W - 1, y);
  if (!shade) return;
  if ((rest & kLeftPixel) || last0 == 0) mix_row(weight, color, shade->c, shade->bytes, 0, std::min(L, c.W), nullptr, shaded);
  if ((rest & kRightPixel) && last0 > 0) mix_row(weight, color, shade->c, shade->bytes, last0, c.W - last0, nullptr, shaded);
}
