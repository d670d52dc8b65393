// Internal to src/cpu: the vector layer that the row kernels written once
// (occlusion_row.inl, density_cells.inl, shade_rows.inl, fill_rows.inl) run
// in at two widths: Lanes8 (AVX2, the build's own target) and Lanes16
// (AVX-512, compiled between SSVIS_WIDE_BEGIN and SSVIS_WIDE_END).
// at_each_width.inl includes a kernel file once per width, inside a
// namespace that names its `S`, so each copy is compiled for its own target.
// Both structs have the same operations; Lanes8's comments say what each
// does.
//
// F: n floats; I: n 32-bit ints; M: a mask of n lanes. Each operation is the
// one IEEE operation its name says, lane by lane (no contraction), so both
// widths give the same bits as the scalar code they mirror, except
// rsqrt_approx (an estimate) and fma (written out, where the scalar code
// has none), which only estimates use: see Lanes8's. min(a, b) is a < b ?
// a : b, as x86's min.
#pragma once

#include "wide.hpp"

#if defined(__AVX2__)
#include <immintrin.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cstdint>
#include <cstring>

namespace ssvis::lanes {

struct Lanes8 {
  static constexpr int n = 8;
  using F = __m256;
  using I = __m256i;
  using M = __m256;  // all-ones lanes

  static F set1(float v) { return _mm256_set1_ps(v); }
  static I set1i(int32_t v) { return _mm256_set1_epi32(v); }
  static I iota() { return _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7); }
  static F add(F a, F b) { return _mm256_add_ps(a, b); }
  static F sub(F a, F b) { return _mm256_sub_ps(a, b); }
  static F mul(F a, F b) { return _mm256_mul_ps(a, b); }
  // a b + c, rounded once (a fused multiply-add: written out, never by
  // contraction; for estimates only, see occlusion_row.inl).
  static F fma(F a, F b, F c) { return _mm256_fmadd_ps(a, b, c); }
  static F div(F a, F b) { return _mm256_div_ps(a, b); }
  static F sqrt(F a) { return _mm256_sqrt_ps(a); }
  // An approximation of 1 / sqrt(a), within a relative error of
  // kRsqrtError (the bound Intel and AMD document) for normal a > 0; 0 for
  // +inf, +inf for 0, and +inf or within the bound for a denormal. The
  // only operation here that is not IEEE-exact: its bits differ between
  // CPUs, so what uses it must not depend on them (see occlusion_row.inl).
  static F rsqrt_approx(F a) { return _mm256_rsqrt_ps(a); }
  static constexpr float kRsqrtError = 1.5f * 0x1p-12f;
  static F neg(F a) { return _mm256_xor_ps(a, _mm256_set1_ps(-0.0f)); }
  static F min(F a, F b) { return _mm256_min_ps(a, b); }
  static F to_float(I a) { return _mm256_cvtepi32_ps(a); }
  static I addi(I a, I b) { return _mm256_add_epi32(a, b); }
  static I subi(I a, I b) { return _mm256_sub_epi32(a, b); }
  static I andi(I a, I b) { return _mm256_and_si256(a, b); }
  static I mini(I a, I b) { return _mm256_min_epi32(a, b); }
  static I srli(I a, int k) { return _mm256_srli_epi32(a, k); }

  // The first `count` (0..n) lanes; masked loads read nothing past them
  // and give 0 in the other lanes.
  static M first(int count) {
    return _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(std::clamp(count, 0, n)), iota()));
  }
  static F load(const float* p) { return _mm256_loadu_ps(p); }
  static F load(const float* p, int count) {
    return count >= n ? _mm256_loadu_ps(p) : _mm256_maskload_ps(p, _mm256_castps_si256(first(count)));
  }
  static I load(const uint32_t* p, int count) {
    const int* q = reinterpret_cast<const int*>(p);
    return count >= n ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q))
                      : _mm256_maskload_epi32(q, _mm256_castps_si256(first(count)));
  }
  // The lanes of m (others 0), reading nothing else.
  static F load(const float* p, M m) { return _mm256_maskload_ps(p, _mm256_castps_si256(m)); }
  // The lanes of m from p, `fill` in the others (read nothing else).
  static F load_or(const float* p, M m, F fill) { return _mm256_blendv_ps(fill, load(p, m), m); }
  // Lanes lo .. hi - 1.
  static M lanes(int lo, int hi) { return _mm256_andnot_ps(first(lo), first(hi)); }
  static I load(const uint32_t* p, M m) {
    return _mm256_maskload_epi32(reinterpret_cast<const int*>(p), _mm256_castps_si256(m));
  }
  // The first `count` lanes to p: a plain store for a whole register (a
  // masked one does not forward to the loads that read it back soon).
  static void store(float* p, int count, F v) {
    if (count >= n)
      _mm256_storeu_ps(p, v);
    else
      _mm256_maskstore_ps(p, _mm256_castps_si256(first(count)), v);
  }
  static void store(uint32_t* p, int count, I v) { store(reinterpret_cast<float*>(p), count, _mm256_castsi256_ps(v)); }
  // The first `count` (0..n / 4) lanes to p, a plain store when all.
  static void store_quarter(float* p, int count, F v) {
    const __m128 lo = _mm256_castps256_ps128(v);
    if (count >= 2)
      _mm_storel_pi(reinterpret_cast<__m64*>(p), lo);
    else if (count == 1)
      _mm_store_ss(p, lo);
  }
  static F as_float(I a) { return _mm256_castsi256_ps(a); }
  static I as_int(F a) { return _mm256_castps_si256(a); }  // the bits
  static I truncate(F a) { return _mm256_cvttps_epi32(a); }
  static F max(F a, F b) { return _mm256_max_ps(a, b); }
  static F select(M m, F a, F b) { return _mm256_blendv_ps(b, a, m); }  // m ? a : b
  static I select(M m, I a, I b) {
    return _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(b), _mm256_castsi256_ps(a), m));
  }
  // The 32-bit words at base[idx[j]] for the lanes of m, 0 in the others.
  static I gather(const void* base, I idx, M m) {
    return _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), static_cast<const int*>(base), idx,
                                       _mm256_castps_si256(m), 4);
  }
  // `count` (1..n) consecutive triples (r g b) from p, a channel a register:
  // lane j of channel ch is element 3 j + ch, of register (3 j + ch) / 8 at
  // (3 j + ch) % 8, so a permute of each register and two blends.
  static void load3(const float* p, int count, F out[3]) {
    struct Pick {
      int32_t at[3][8], from1[3][8], from2[3][8];  // the permute; the lanes from registers 1 and 2
    };
    alignas(32) static constexpr Pick kPick = [] {
      Pick t{};
      for (int ch = 0; ch < 3; ++ch)
        for (int j = 0; j < 8; ++j) {
          const int e = 3 * j + ch;
          t.at[ch][j] = e % 8, t.from1[ch][j] = e / 8 == 1 ? -1 : 0, t.from2[ch][j] = e / 8 == 2 ? -1 : 0;
        }
      return t;
    }();
    auto row = [](const int32_t* r) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(r)); };
    F v[3];
    for (int k = 0; k < 3; ++k) v[k] = load(p + 8 * k, 3 * count - 8 * k);
    for (int ch = 0; ch < 3; ++ch) {
      const I idx = row(kPick.at[ch]);
      const F c = _mm256_blendv_ps(_mm256_permutevar8x32_ps(v[0], idx), _mm256_permutevar8x32_ps(v[1], idx),
                                   _mm256_castsi256_ps(row(kPick.from1[ch])));
      out[ch] = _mm256_blendv_ps(c, _mm256_permutevar8x32_ps(v[2], idx), _mm256_castsi256_ps(row(kPick.from2[ch])));
    }
  }
  // `count` (0..n) lanes of q[0], q[1], q[2], each 0..255, interleaved
  // (r g b r g b ...), to p: as words r | g << 8 | b << 16
  // (store_rgb_words). (With two byte packs a channel, an unpack, four
  // byte shuffles and two ORs it took twice the instructions.)
  [[gnu::always_inline]] static void store3_u8(uint8_t* p, int count, const I q[3]) {
    store_rgb_words(p, count, rgb_word(q));
  }
  // q[0] | q[1] << 8 | q[2] << 16, for lanes of 0..255.
  static I rgb_word(const I q[3]) {
    return _mm256_or_si256(q[0], _mm256_or_si256(_mm256_slli_epi32(q[1], 8), _mm256_slli_epi32(q[2], 16)));
  }
  // Bytes 0, 1 and 2 (r g b) of `count` (0..n) lanes' words, interleaved
  // (r g b r g b ...), to p: a byte shuffle within each 128-bit half (its
  // 4 words' 12 bytes to its first 12) and a permute of the 32-bit words.
  [[gnu::always_inline]] static void store_rgb_words(uint8_t* p, int count, I word) {
    const __m256i bytes = _mm256_shuffle_epi8(
        word, _mm256_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12,
                               13, 14, -1, -1, -1, -1));
    const __m256i packed = _mm256_permutevar8x32_epi32(bytes, _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 3, 7));
    const __m128i o0 = _mm256_castsi256_si128(packed), o1 = _mm256_extracti128_si256(packed, 1);
    const int c = 3 * std::clamp(count, 0, n);
    if (c == 3 * n) {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(p), o0);
      _mm_storel_epi64(reinterpret_cast<__m128i*>(p + 16), o1);
      return;
    }
    alignas(16) uint8_t out[32];
    _mm_store_si128(reinterpret_cast<__m128i*>(out), o0);
    _mm_store_si128(reinterpret_cast<__m128i*>(out + 16), o1);
    std::memcpy(p, out, size_t(c));
  }
  static I ori(I a, I b) { return _mm256_or_si256(a, b); }
  static I slli(I a, int k) { return _mm256_slli_epi32(a, k); }
  static M eq(M m, I a, I b) { return _mm256_and_ps(m, _mm256_castsi256_ps(_mm256_cmpeq_epi32(a, b))); }
  static M lt(M m, I a, I b) { return _mm256_and_ps(m, _mm256_castsi256_ps(_mm256_cmpgt_epi32(b, a))); }
  static F add_where(M m, F acc, F a) { return _mm256_blendv_ps(acc, _mm256_add_ps(acc, a), m); }  // m ? acc + a : acc
  static F div_where(M m, F a, F b) { return _mm256_blendv_ps(a, _mm256_div_ps(a, b), m); }        // m ? a / b : a
  // Lane j: element idx[j] (0..2n-1) of a then b.
  static F pick2(F a, F b, I idx) {
    return _mm256_blendv_ps(_mm256_permutevar8x32_ps(a, idx), _mm256_permutevar8x32_ps(b, idx),
                            _mm256_castsi256_ps(_mm256_cmpgt_epi32(idx, _mm256_set1_epi32(7))));
  }
  // Lane j: element 2 j + odd of the 2n elements of a then b.
  static F deinterleave(F a, F b, int odd) {
    const I idx = odd ? _mm256_setr_epi32(1, 3, 5, 7, 1, 3, 5, 7) : _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
    return _mm256_blend_ps(_mm256_permutevar8x32_ps(a, idx), _mm256_permutevar8x32_ps(b, idx), 0xf0);
  }
  static I deinterleave(I a, I b, int odd) {
    return _mm256_castps_si256(deinterleave(_mm256_castsi256_ps(a), _mm256_castsi256_ps(b), odd));
  }
  // Three registers from p, of which the first `count` floats are read (the
  // rest are 0), and lane j's element idx[j] (0..3n-1) of them.
  static void load3n(const float* p, int count, F v[3]) {
    for (int k = 0; k < 3; ++k) v[k] = load(p + n * k, count - n * k);
  }
  static F pick3n(const F v[3], I idx) {
    const F a = _mm256_permutevar8x32_ps(v[0], idx), b = _mm256_permutevar8x32_ps(v[1], idx);
    const F c = _mm256_permutevar8x32_ps(v[2], idx);  // permutevar8x32 reads idx's low 3 bits
    const F ab = _mm256_blendv_ps(a, b, _mm256_castsi256_ps(_mm256_cmpgt_epi32(idx, _mm256_set1_epi32(7))));
    return _mm256_blendv_ps(ab, c, _mm256_castsi256_ps(_mm256_cmpgt_epi32(idx, _mm256_set1_epi32(15))));
  }
  // The first `count` (0..n) lanes of c[0..2] (store3) or c[0..3] (store4)
  // interleaved, c[0] c[1] ... per lane, to p.
  [[gnu::always_inline]] static void store3(float* p, int count, const F c[3]) {
    // Output element e (of register e / 8) is lane e / 3's channel e % 3:
    // a permute of each channel and two blends.
    struct Put {
      int32_t at[3][8], ch1[3][8], ch2[3][8];
    };
    alignas(32) static constexpr Put kPut = [] {
      Put t{};
      for (int k = 0; k < 3; ++k)
        for (int j = 0; j < 8; ++j) {
          const int e = 8 * k + j;
          t.at[k][j] = e / 3, t.ch1[k][j] = e % 3 == 1 ? -1 : 0, t.ch2[k][j] = e % 3 == 2 ? -1 : 0;
        }
      return t;
    }();
    auto row = [](const int32_t* r) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(r)); };
    for (int k = 0; k < 3; ++k) {
      const I idx = row(kPut.at[k]);
      F v = _mm256_permutevar8x32_ps(c[0], idx);
      v = _mm256_blendv_ps(v, _mm256_permutevar8x32_ps(c[1], idx), _mm256_castsi256_ps(row(kPut.ch1[k])));
      v = _mm256_blendv_ps(v, _mm256_permutevar8x32_ps(c[2], idx), _mm256_castsi256_ps(row(kPut.ch2[k])));
      store(p + 8 * k, 3 * count - 8 * k, v);
    }
  }
  [[gnu::always_inline]] static void store4(float* p, int count, const F c[4]) {
    // A 4x4 transpose in each 128-bit half (lanes 0-3 and 4-7), then the
    // halves put in lane order.
    const F t0 = _mm256_unpacklo_ps(c[0], c[1]), t1 = _mm256_unpackhi_ps(c[0], c[1]);
    const F t2 = _mm256_unpacklo_ps(c[2], c[3]), t3 = _mm256_unpackhi_ps(c[2], c[3]);
    const F u0 = _mm256_shuffle_ps(t0, t2, 0x44), u1 = _mm256_shuffle_ps(t0, t2, 0xee);  // lanes 0, 1 | 4, 5
    const F u2 = _mm256_shuffle_ps(t1, t3, 0x44), u3 = _mm256_shuffle_ps(t1, t3, 0xee);  // 2, 3 | 6, 7
    const F out[4] = {_mm256_permute2f128_ps(u0, u1, 0x20), _mm256_permute2f128_ps(u2, u3, 0x20),
                      _mm256_permute2f128_ps(u0, u1, 0x31), _mm256_permute2f128_ps(u2, u3, 0x31)};
    for (int k = 0; k < 4; ++k) store(p + 8 * k, 4 * count - 8 * k, out[k]);
  }
  // Lane j: p[2 j] | p[2 j + 1] << 8, of `count` (0..2n) bytes (the rest 0).
  [[gnu::always_inline]] static I load_u8_pairs(const uint8_t* p, int count) {
    if (count >= 2 * n) return _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
    alignas(16) uint8_t b[2 * n] = {};
    std::memcpy(b, p, size_t(std::clamp(count, 0, 2 * n)));
    return _mm256_cvtepu16_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(b)));
  }
  // `count` bytes, zero-extended to a lane each.
  [[gnu::always_inline]] static I load_u8(const uint8_t* p, int count) {
    if (count >= n) return _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
    if (count == n / 2) {  // a group's cells one level up (the fill's background test)
      int32_t h;
      std::memcpy(&h, p, sizeof h);
      return _mm256_cvtepu8_epi32(_mm_cvtsi32_si128(h));
    }
    int64_t b = 0;
    std::memcpy(&b, p, size_t(std::max(count, 0)));
    return _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(b));
  }
  // Lane j of v at lane idx[j] (0..n-1).
  static F permute(F v, I idx) { return _mm256_permutevar8x32_ps(v, idx); }
  static I permute(I v, I idx) { return _mm256_permutevar8x32_epi32(v, idx); }

  static M lt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
  static M gt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
  static M nge(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_NGE_UQ); }  // not a >= b: a < b or a NaN
  static M ge(I a, I b) { return _mm256_castsi256_ps(_mm256_xor_si256(_mm256_cmpgt_epi32(b, a), _mm256_set1_epi32(-1))); }
  // m and (a < b), m and (a > b), m and (a != b)
  static M lt(M m, F a, F b) { return _mm256_and_ps(m, lt(a, b)); }
  static M ne(M m, I a, I b) {
    return _mm256_andnot_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(a, b)), m);
  }
  static M gt(M m, F a, F b) { return _mm256_and_ps(m, gt(a, b)); }
  static M both(M a, M b) { return _mm256_and_ps(a, b); }
  static M but(M a, M b) { return _mm256_andnot_ps(b, a); }  // a and not b
  static unsigned bits(M m) { return unsigned(_mm256_movemask_ps(m)); }
  // m ? min(a, s) : s
  static F min_where(F s, M m, F a) { return _mm256_blendv_ps(s, _mm256_min_ps(a, s), m); }
  static F max_where(F s, M m, F a) { return _mm256_blendv_ps(s, _mm256_max_ps(a, s), m); }
  // The largest of v's lanes in m (INT_MIN when m is empty).
  static int max_where(M m, I v) {
    I x = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(_mm256_set1_epi32(INT_MIN)),
                                               _mm256_castsi256_ps(v), m));
    x = _mm256_max_epi32(x, _mm256_permute2x128_si256(x, x, 1));
    x = _mm256_max_epi32(x, _mm256_shuffle_epi32(x, _MM_SHUFFLE(1, 0, 3, 2)));
    x = _mm256_max_epi32(x, _mm256_shuffle_epi32(x, _MM_SHUFFLE(2, 3, 0, 1)));
    return _mm256_cvtsi256_si32(x);
  }
  // The smallest lane (of values that are not NaN).
  static float reduce_min(F v) {
    __m128 x = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    x = _mm_min_ps(x, _mm_movehl_ps(x, x));
    x = _mm_min_ss(x, _mm_movehdup_ps(x));
    return _mm_cvtss_f32(x);
  }
  // The largest lane (of values that are not NaN).
  static float reduce_max(F v) {
    __m128 x = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    x = _mm_max_ps(x, _mm_movehl_ps(x, x));
    x = _mm_max_ss(x, _mm_movehdup_ps(x));
    return _mm_cvtss_f32(x);
  }
  static F sum8(const F s[8]) {
    F a = _mm256_setzero_ps();
    for (int k = 0; k < 8; ++k) a = _mm256_add_ps(a, s[k]);
    return a;
  }
  // count (0..n) bytes: `yes` in the lanes of m and `on`, `no` in those of
  // m alone, 0 elsewhere.
  [[gnu::always_inline]] static void store_u8(uint8_t* p, int count, M m, M on, uint8_t yes, uint8_t no) {
    const I v = select(m, select(on, set1i(yes), set1i(no)), set1i(0));
    const __m128i w = _mm_packus_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
    const __m128i b = _mm_packus_epi16(w, w);  // the 8 lanes' bytes (all 0..255)
    if (count >= n) {
      _mm_storel_epi64(reinterpret_cast<__m128i*>(p), b);
      return;
    }
    alignas(16) uint8_t out[16];
    _mm_store_si128(reinterpret_cast<__m128i*>(out), b);
    std::memcpy(p, out, size_t(std::max(count, 0)));
  }
};

}  // namespace ssvis::lanes
#endif  // __AVX2__

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
namespace ssvis::lanes {

struct Lanes16 {
  static constexpr int n = 16;
  using F = __m512;
  using I = __m512i;
  using M = __mmask16;

  static F set1(float v) { return _mm512_set1_ps(v); }
  static I set1i(int32_t v) { return _mm512_set1_epi32(v); }
  static I iota() { return _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15); }
  static F add(F a, F b) { return _mm512_add_ps(a, b); }
  static F sub(F a, F b) { return _mm512_sub_ps(a, b); }
  static F mul(F a, F b) { return _mm512_mul_ps(a, b); }
  static F fma(F a, F b, F c) { return _mm512_fmadd_ps(a, b, c); }
  static F div(F a, F b) { return _mm512_div_ps(a, b); }
  static F sqrt(F a) { return _mm512_sqrt_ps(a); }
  static F rsqrt_approx(F a) { return _mm512_rsqrt14_ps(a); }
  static constexpr float kRsqrtError = 0x1p-14f;
  static F neg(F a) { return _mm512_xor_ps(a, _mm512_set1_ps(-0.0f)); }
  static F min(F a, F b) { return _mm512_min_ps(a, b); }
  static F to_float(I a) { return _mm512_cvtepi32_ps(a); }
  static I addi(I a, I b) { return _mm512_add_epi32(a, b); }
  static I subi(I a, I b) { return _mm512_sub_epi32(a, b); }
  static I andi(I a, I b) { return _mm512_and_si512(a, b); }
  static I mini(I a, I b) { return _mm512_min_epi32(a, b); }
  static I srli(I a, int k) { return _mm512_srli_epi32(a, unsigned(k)); }

  static M first(int count) { return wide::first(count); }
  static F load(const float* p) { return _mm512_loadu_ps(p); }
  static F load(const float* p, int count) { return wide::load_ps(p, count); }
  static I load(const uint32_t* p, int count) { return wide::load_epi32(p, count); }
  static F load(const float* p, M m) { return _mm512_maskz_loadu_ps(m, p); }
  static F load_or(const float* p, M m, F fill) { return _mm512_mask_loadu_ps(fill, m, p); }
  static M lanes(int lo, int hi) { return M(first(hi) & ~first(lo)); }
  static I load(const uint32_t* p, M m) { return _mm512_maskz_loadu_epi32(m, p); }
  static I load_u8(const uint8_t* p, int count) { return _mm512_cvtepu8_epi32(wide::load_epi8(p, count)); }
  static void store(float* p, int count, F v) { wide::store_ps(p, count, v); }
  static void store(uint32_t* p, int count, I v) { wide::store_epi32(p, count, v); }
  static void store_quarter(float* p, int count, F v) { wide::store4_ps(p, count, _mm512_castps512_ps128(v)); }
  static F as_float(I a) { return _mm512_castsi512_ps(a); }
  static I as_int(F a) { return _mm512_castps_si512(a); }
  static I truncate(F a) { return _mm512_cvttps_epi32(a); }
  static F max(F a, F b) { return _mm512_max_ps(a, b); }
  static F select(M m, F a, F b) { return _mm512_mask_blend_ps(m, b, a); }
  static I select(M m, I a, I b) { return _mm512_mask_blend_epi32(m, b, a); }
  static I gather(const void* base, I idx, M m) {
    return _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), m, idx, base, 4);
  }
  static I ori(I a, I b) { return _mm512_or_si512(a, b); }
  static I slli(I a, int k) { return _mm512_slli_epi32(a, unsigned(k)); }
  static M eq(M m, I a, I b) { return _mm512_mask_cmpeq_epi32_mask(m, a, b); }
  static M lt(M m, I a, I b) { return _mm512_mask_cmplt_epi32_mask(m, a, b); }
  static F add_where(M m, F acc, F a) { return _mm512_mask_add_ps(acc, m, acc, a); }
  static F div_where(M m, F a, F b) { return _mm512_mask_div_ps(a, m, a, b); }
  static F pick2(F a, F b, I idx) { return _mm512_permutex2var_ps(a, idx, b); }
  static I deinterleave(I a, I b, int odd) {
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    return _mm512_permutex2var_epi32(a, odd ? _mm512_add_epi32(even, _mm512_set1_epi32(1)) : even, b);
  }
  static F deinterleave(F a, F b, int odd) {
    return _mm512_castsi512_ps(deinterleave(_mm512_castps_si512(a), _mm512_castps_si512(b), odd));
  }
  static void load3n(const float* p, int count, F v[3]) { wide::load48(p, count, v); }
  static F pick3n(const F v[3], I idx) { return wide::pick48(v, idx); }
  [[gnu::always_inline]] static void store3(float* p, int count, const F c[3]) {
    // Permutes that write 16 lanes' r, g, b as 48 consecutive floats:
    // element e of the output is lane e / 3's channel e % 3. [0]: r or g
    // from (r, g); [1]: b from b, the rest from the first result.
    static constexpr std::array<std::array<std::array<int32_t, 16>, 3>, 2> kInterleave = [] {
      std::array<std::array<std::array<int32_t, 16>, 3>, 2> t{};
      for (int k = 0; k < 3; ++k)
        for (int j = 0; j < 16; ++j) {
          const int e = 16 * k + j, l = e / 3, ch = e % 3;
          t[0][size_t(k)][size_t(j)] = ch == 0 ? l : 16 + l;
          t[1][size_t(k)][size_t(j)] = ch == 2 ? 16 + l : j;
        }
      return t;
    }();
    for (int k = 0; k < 3; ++k) {
      const __m512 rg = _mm512_permutex2var_ps(c[0], _mm512_loadu_si512(kInterleave[0][size_t(k)].data()), c[1]);
      const __m512 v = _mm512_permutex2var_ps(rg, _mm512_loadu_si512(kInterleave[1][size_t(k)].data()), c[2]);
      wide::store_ps(p + 16 * k, 3 * count - 16 * k, v);
    }
  }
  [[gnu::always_inline]] static void store4(float* p, int count, const F c[4]) {
    // A 4x4 transpose in each 128-bit lane, then the lanes put in order.
    const __m512 t0 = _mm512_unpacklo_ps(c[0], c[1]), t1 = _mm512_unpackhi_ps(c[0], c[1]);
    const __m512 t2 = _mm512_unpacklo_ps(c[2], c[3]), t3 = _mm512_unpackhi_ps(c[2], c[3]);
    const __m512 u0 = _mm512_shuffle_ps(t0, t2, 0x44), u1 = _mm512_shuffle_ps(t0, t2, 0xee);  // lanes 4q, 4q+1
    const __m512 u2 = _mm512_shuffle_ps(t1, t3, 0x44), u3 = _mm512_shuffle_ps(t1, t3, 0xee);  // 4q+2, 4q+3
    const __m512 v0 = _mm512_shuffle_f32x4(u0, u1, 0x44), v1 = _mm512_shuffle_f32x4(u2, u3, 0x44);
    const __m512 v2 = _mm512_shuffle_f32x4(u0, u1, 0xee), v3 = _mm512_shuffle_f32x4(u2, u3, 0xee);
    const __m512 out[4] = {_mm512_shuffle_f32x4(v0, v1, 0x88), _mm512_shuffle_f32x4(v0, v1, 0xdd),
                           _mm512_shuffle_f32x4(v2, v3, 0x88), _mm512_shuffle_f32x4(v2, v3, 0xdd)};
    for (int k = 0; k < 4; ++k) wide::store_ps(p + 16 * k, 4 * count - 16 * k, out[k]);
  }
  static I load_u8_pairs(const uint8_t* p, int count) {
    const int c = std::clamp(count, 0, 32);
    return _mm512_cvtepu16_epi32(c == 32 ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))
                                         : _mm256_maskz_loadu_epi8(__mmask32((uint64_t(1) << c) - 1), p));
  }
  static void load3(const float* p, int count, F out[3]) {
    F v[3];
    wide::load48(p, 3 * count, v);
    for (int ch = 0; ch < 3; ++ch) out[ch] = wide::channel3(v, ch);
  }
  // `count` (0..n) lanes of q[0], q[1], q[2], each 0..255, interleaved
  // (r g b r g b ...), to p: as words r | g << 8 | b << 16
  // (store_rgb_words). (With a byte pack a channel and nine byte shuffles
  // and six ORs of the 128-bit registers they fit in, it took three times
  // the instructions.)
  [[gnu::always_inline]] static void store3_u8(uint8_t* p, int count, const I q[3]) {
    store_rgb_words(p, count, rgb_word(q));
  }
  // q[0] | q[1] << 8 | q[2] << 16, for lanes of 0..255.
  static I rgb_word(const I q[3]) {
    return _mm512_ternarylogic_epi32(q[0], _mm512_slli_epi32(q[1], 8), _mm512_slli_epi32(q[2], 16), 0xfe);
  }
  // Bytes 0, 1 and 2 (r g b) of `count` (0..n) lanes' words, interleaved
  // (r g b r g b ...), to p: a byte shuffle within each 128-bit lane (its
  // 4 words' 12 bytes to its first 12) and a permute of the 32-bit words.
  [[gnu::always_inline]] static void store_rgb_words(uint8_t* p, int count, I word) {
    const __m512i within = _mm512_broadcast_i32x4(_mm_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1));
    const __m512i packed = _mm512_permutexvar_epi32(
        _mm512_setr_epi32(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 3, 7, 11, 15), _mm512_shuffle_epi8(word, within));
    if (count >= n) {
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), _mm512_castsi512_si256(packed));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(p + 32), _mm512_extracti32x4_epi32(packed, 2));
      return;
    }
    const int c = 3 * std::max(count, 0);
    _mm512_mask_storeu_epi8(p, __mmask64((uint64_t(1) << c) - 1), packed);
  }
  static F permute(F v, I idx) { return _mm512_permutexvar_ps(idx, v); }
  static I permute(I v, I idx) { return _mm512_permutexvar_epi32(idx, v); }

  static M lt(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_LT_OQ); }
  static M gt(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_GT_OQ); }
  static M nge(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_NGE_UQ); }  // not a >= b: a < b or a NaN
  static M ge(I a, I b) { return _mm512_cmpge_epi32_mask(a, b); }
  static M lt(M m, F a, F b) { return _mm512_mask_cmp_ps_mask(m, a, b, _CMP_LT_OQ); }
  static M gt(M m, F a, F b) { return _mm512_mask_cmp_ps_mask(m, a, b, _CMP_GT_OQ); }
  static M ne(M m, I a, I b) { return _mm512_mask_cmpneq_epi32_mask(m, a, b); }
  static M both(M a, M b) { return M(a & b); }
  static M but(M a, M b) { return M(a & ~b); }
  static unsigned bits(M m) { return unsigned(m); }
  static F min_where(F s, M m, F a) { return _mm512_mask_min_ps(s, m, a, s); }
  static F max_where(F s, M m, F a) { return _mm512_mask_max_ps(s, m, a, s); }
  static int max_where(M m, I v) { return _mm512_mask_reduce_max_epi32(m, v); }
  static float reduce_min(F v) { return _mm512_reduce_min_ps(v); }
  static float reduce_max(F v) { return _mm512_reduce_max_ps(v); }
  static F sum8(const F s[8]) {
    F a = _mm512_setzero_ps();
    for (int k = 0; k < 8; ++k) a = _mm512_add_ps(a, s[k]);
    return a;
  }
  static void store_u8(uint8_t* p, int count, M m, M on, uint8_t yes, uint8_t no) {
    const __m128i b = _mm_mask_blend_epi8(on, _mm_set1_epi8(char(no)), _mm_set1_epi8(char(yes)));
    wide::store_epi8(p, count, _mm_maskz_mov_epi8(m, b));
  }
};

}  // namespace ssvis::lanes
SSVIS_WIDE_END
#endif  // SSVIS_WIDE
