// Internal to src/cpu: what the 16-lane AVX-512 code builds on (Lanes16 in
// lanes.hpp, the projection's chunk_wide; see wide_simd() in stages.hpp).
// It is compiled with GCC's target pragma, next to the AVX2 code, and runs
// only where the CPU has AVX-512; a portable build (-DSSVIS_AVX2=OFF) keeps
// the generic code alone.
#pragma once

#if defined(__AVX2__) && defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define SSVIS_WIDE 1
#else
#define SSVIS_WIDE 0
#endif

#if SSVIS_WIDE
#include <immintrin.h>

#include <algorithm>

// Code between these is built for AVX-512 F, BW, VL and DQ. GCC 12's
// AVX-512 headers seed results with _mm512_undefined_*(), which
// -W(maybe-)uninitialized reports inside such intrinsics (GCC bug 105593).
#define SSVIS_WIDE_BEGIN                                                   \
  _Pragma("GCC push_options")                                              \
  _Pragma("GCC target(\"avx512f,avx512bw,avx512vl,avx512dq\")")            \
  _Pragma("GCC diagnostic push")                                           \
  _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")              \
  _Pragma("GCC diagnostic ignored \"-Wuninitialized\"")
#define SSVIS_WIDE_END _Pragma("GCC diagnostic pop") _Pragma("GCC pop_options")

SSVIS_WIDE_BEGIN
namespace ssvis::wide {

// The first n (1..16) lanes of a register from or to memory: plain loads
// and stores when n is 16, masked ones (which touch nothing past n) for a
// row's or run's last partial vector. A masked store does not forward to
// the loads that read it back soon after, so a masked store of every
// vector slows its readers (the projection's scatter: 4.5 -> 6.0 ms).
inline __mmask16 first(int n) { return __mmask16((1u << std::clamp(n, 0, 16)) - 1); }
inline __m512i load_epi32(const void* p, int n) {
  return n >= 16 ? _mm512_loadu_si512(p) : _mm512_maskz_loadu_epi32(first(n), p);
}
inline void store_epi32(void* p, int n, __m512i v) {
  if (n >= 16)
    _mm512_storeu_si512(p, v);
  else
    _mm512_mask_storeu_epi32(p, first(n), v);
}
inline __m512 load_ps(const float* p, int n) { return _mm512_castsi512_ps(load_epi32(p, n)); }
inline void store_ps(float* p, int n, __m512 v) { store_epi32(p, n, _mm512_castps_si512(v)); }
inline __m128i load_epi8(const void* p, int n) {
  return n >= 16 ? _mm_loadu_si128(static_cast<const __m128i*>(p)) : _mm_maskz_loadu_epi8(first(n), p);
}
inline void store_epi8(void* p, int n, __m128i v) {
  if (n >= 16)
    _mm_storeu_si128(static_cast<__m128i*>(p), v);
  else
    _mm_mask_storeu_epi8(p, first(n), v);
}
// The first n (1..4) floats of v.
inline void store4_ps(float* p, int n, __m128 v) {
  if (n >= 4)
    _mm_storeu_ps(p, v);
  else
    _mm_mask_storeu_ps(p, __mmask8((1u << std::max(n, 0)) - 1), v);
}

// 48 consecutive floats as three registers, of which the first n are read
// (the rest are 0), and lane j's element idx[j] (0..47) of them: two
// permutes and a blend.
inline void load48(const float* p, int n, __m512 v[3]) {
  for (int k = 0; k < 3; ++k) v[k] = load_ps(p + 16 * k, n - 16 * k);
}
inline __m512 pick48(const __m512 v[3], __m512i idx) {
  const __m512 lo = _mm512_permutex2var_ps(v[0], idx, v[1]);
  const __m512 hi = _mm512_permutexvar_ps(idx, v[2]);  // idx - 32 for idx in 32..47
  return _mm512_mask_blend_ps(_mm512_cmpge_epi32_mask(idx, _mm512_set1_epi32(32)), lo, hi);
}
// Channel ch (0..2) of 16 consecutive triples (x y z, r g b) in v, a lane each.
inline __m512 channel3(const __m512 v[3], int ch) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  return pick48(v, _mm512_add_epi32(_mm512_mullo_epi32(lane, _mm512_set1_epi32(3)), _mm512_set1_epi32(ch)));
}

}  // namespace ssvis::wide
SSVIS_WIDE_END
#endif  // SSVIS_WIDE
