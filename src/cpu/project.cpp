// Stage 1: project every point to one pixel; the nearest wins.
//
// Each pixel holds a 64-bit key (depth bits << 32 | point index); the
// smallest key wins: the nearest point, then the lowest index. Each thread
// owns a band of rows and takes the minima there, so the winner does not
// depend on the order or the thread count.
#include <omp.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#if defined(__AVX2__)
#include <immintrin.h>
#endif
#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"
#include "wide.hpp"

namespace ssvis {
namespace {
// Culled points go to one of a few slots per thread, so that their
// read-min-write steps do not form one chain through a single word.
constexpr int kDummySlots = 16;
// project()'s chunks of points, the key lines prefetched (every 4th
// point's), and the lines of the next chunk's positions prefetched per 16
// points (see project()).
constexpr int kChunk = 512, kPrefetchStride = 4, kStreamLines = 4;

// The minimum of pixel pp[j]'s key and key pk[j] into the key image.
[[gnu::always_inline]] inline void take_minimum(uint64_t* keys, const uint32_t* pp, const uint64_t* pk, int j) {
  uint64_t& slot = keys[pp[j]];
  slot = pk[j] < slot ? pk[j] : slot;
}
// The minima of the pixels pp[j] and keys pk[j] for j in [j0, j1) into the
// key image; unrolled, N of them from j0.
[[gnu::always_inline]] inline void take_minima(uint64_t* keys, const uint32_t* pp, const uint64_t* pk, int j0, int j1) {
  for (int j = j0; j < j1; ++j) take_minimum(keys, pp, pk, j);
}
template <int N>
[[gnu::always_inline]] inline void take_minima(uint64_t* keys, const uint32_t* pp, const uint64_t* pk, int j0) {
#pragma GCC unroll 16
  for (int j = j0; j < j0 + N; ++j) take_minimum(keys, pp, pk, j);
}

// A thread's scatter across its chunks (see project()): the minima of the
// chunk before, still to take, and the next chunk's positions and payload
// words still to prefetch. The kernels (chunk_avx2, chunk_wide) work on a
// local copy for the chunk, whose members stay in registers: through a
// lambda that captured this state by reference, every step read and wrote
// it in memory, since the kernels' stores may alias it (40-odd scalar
// instructions per 16 points; see chunk_wide).
struct Scatter {
  uint64_t* keys;
  const uint32_t* pix = nullptr;  // the chunk before's pixels and keys
  const uint64_t* kk = nullptr;
  int pending = 0, taken = 0;  // its points, and those already taken
  int quarter = 0;  // pending / 4 when its minima go round the quarters (see order), else 0
  const char *ahead = nullptr, *ahead_end = nullptr;
  const char *words_ahead = nullptr, *words_end = nullptr;
  // The key line of a pixel of this chunk (or a culled lane's dummy slot:
  // harmless), for its minimum a chunk later. The kernels take every
  // kPrefetchStride-th lane's pixel from the register; loaded back from the
  // pixels just stored, the projection took longer: with AVX-512 by 3.5,
  // 3.4 and 4.5% on the room, 2.0 and 2.5% on lms400 (bun0 +1.2%, within
  // noise); with AVX2 by 9.3 and 10.3% on the room, 4.5% on lms400, 2.9%
  // on bun0 (bench/ab/run).
  void key_line(uint32_t pixel) const { __builtin_prefetch(keys + pixel, 1, 3); }
  // After a step of L points: a few lines of the next chunk's positions
  // (kStreamLines per 16 points) and, where `words`, a line of its payload
  // words (one per 16 points); L minima of the chunk before.
  template <int L>
  [[gnu::always_inline]] void step(bool words) {
    static_assert(16 % L == 0);
    for (int i = 0; i < kStreamLines * L / 16 && ahead < ahead_end; ++i, ahead += 64) __builtin_prefetch(ahead, 0, 3);
    if (words && words_ahead < words_end) __builtin_prefetch(words_ahead, 0, 3), words_ahead += 64;
    if (quarter == 0) {
      if (taken + L <= pending) {
        take_minima<L>(keys, pix, kk, taken);
        taken += L;
        return;
      }
    } else if (taken + L <= 4 * quarter) {  // (taken is a multiple of L, so of 4, here)
      const int base = taken >> 2;
#pragma GCC unroll 16
      for (int i = 0; i < L; ++i) take_minimum(keys, pix, kk, (i & 3) * quarter + base + (i >> 2));  // order(taken + i)
      taken += L;
      return;
    }
    take_rest();
  }
  // The point whose minimum is taken t-th: with `quarter` (q), the first
  // 4 q go round the four quarters (0, q, 2q, 3q, 1, q + 1, ...) and the
  // rest (fewer than 4) follow in order; without, all in order.
  int order(int t) const { return t < 4 * quarter ? (t & 3) * quarter + (t >> 2) : t; }
  // The chunk before's minima not yet taken.
  void take_rest() {
    if (quarter == 0) {
      take_minima(keys, pix, kk, taken, pending);
      taken = pending;
      return;
    }
    for (; taken < pending; ++taken) take_minimum(keys, pix, kk, order(taken));
  }
};

// The 8 corners of box b in camera space, corner c (bit 0: max x, bit 1:
// max y, bit 2: max z) in lane c of each coordinate: the one transform of
// the three box tests below, each a loop over the 8 lanes that vectorizes
// (the box tests took 4% of the projection with the corners one by one).
struct Corners {
  alignas(32) float x[8], y[8], z[8];
};
Corners corners_in_camera(const std::array<float, 6>& b, const ViewTransform& v) {
  const float* R = v.R;
  const float* t = v.t;
  Corners q;
#pragma omp simd
  for (int c = 0; c < 8; ++c) {
    const float px = (c & 1) ? b[3] : b[0], py = (c & 2) ? b[4] : b[1], pz = (c & 4) ? b[5] : b[2];
    q.x[c] = R[0] * px + R[1] * py + R[2] * pz + t[0];
    q.y[c] = R[3] * px + R[4] * py + R[5] * pz + t[1];
    q.z[c] = R[6] * px + R[7] * py + R[8] * pz + t[2];
  }
  return q;
}
// The three box tests on a box's corners in camera space (see box_in_view,
// box_rows, box_inside), so that project() transforms each box's corners
// once for all three.
bool corners_in_view(const Corners& q, const ViewTransform& v);
void corners_rows(const Corners& q, const ViewTransform& v, int H, int& lo, int& hi);
bool corners_inside(const Corners& q, const ViewTransform& v);
// project()'s first pass over a chunk of cn points from c0 in a portable
// build (the AVX2 and AVX-512 kernels below do the same operations in the
// same order): each point's pixel, or one of the thread's dummy slots when
// it is culled or lands outside the band, and its key, whose low word is
// the index, the color or the intensity's bits (P; `carried`: the colors or
// the intensities). `checked`: the per-point tests (a unit not wholly
// inside the view and the band). Returns the points that land in the band.
// A function for each payload: with the choice inside the loops GCC's AVX2
// projection of the indices ran at a fifth of its speed, and as a lambda
// within project() the 16-lane path ran 25% slower (4.0 -> 5.0 ms).
template <Payload P>
int chunk_narrow(const Vec3f* pts, const uint32_t* carried, int64_t c0, int cn, bool checked,
                 const ViewTransform& view, float band_lo, float band_hi, int W, int H, uint32_t dummy,
                 uint32_t* cp, uint64_t* ck) {
  // Locals, captured by value below: through references to R and t, GCC no
  // longer vectorizes the loops (5.6 ms against 3.8).
  float R[9], t[3];
  std::copy(view.R, view.R + 9, R);
  std::copy(view.t, view.t + 3, t);
  const float fx = view.fx, fy = view.fy, cx = view.cx, cy = view.cy, near = view.near;
  const float fW = view.width, fH = view.height;
  struct Zuv {
    float z, u, v;
  };
  auto to_pixel = [=](int64_t i) {
    const Vec3f p = pts[i];
    const float z = R[6] * p.x + R[7] * p.y + R[8] * p.z + t[2];
    const float x = R[0] * p.x + R[1] * p.y + R[2] * p.z + t[0];
    const float y = R[3] * p.x + R[4] * p.y + R[5] * p.z + t[1];
    const float inv = 1.0f / z;
    return Zuv{z, fx * x * inv + cx, fy * y * inv + cy};
  };
  auto low = [=](int64_t i) {
    if constexpr (P == Payload::Color)
      return uint64_t(carried[i] & kColorBits);
    else if constexpr (P == Payload::Intensity)
      return uint64_t(carried_intensity_bits(carried[i]));
    else
      return uint64_t(uint32_t(i));
  };
  int valid = 0;
  if (checked) {
#pragma omp simd reduction(+ : valid)
    for (int j = 0; j < cn; ++j) {
      const auto [z, u, v] = to_pixel(c0 + j);
      // Comparisons are false for NaN, so non-finite points are culled.
      const bool ok = (z > near) & (u >= 0.0f) & (u < fW) & (v >= 0.0f) & (v < fH);
      // u < fW in float can still round to W when cast; clamp.
      const int px = std::min(int(ok ? u : 0.0f), W - 1), py = std::min(int(ok ? v : 0.0f), H - 1);
      const bool mine = ok & (float(py) >= band_lo) & (float(py) < band_hi);
      cp[j] = mine ? uint32_t(py) * uint32_t(W) + uint32_t(px) : dummy + uint32_t(j % kDummySlots);
      ck[j] = (uint64_t(std::bit_cast<uint32_t>(z)) << 32) | low(c0 + j);
      valid += mine;
    }
    return valid;
  }
  // The same arithmetic, so the same pixels and keys.
#pragma omp simd
  for (int j = 0; j < cn; ++j) {
    const auto [z, u, v] = to_pixel(c0 + j);
    cp[j] = uint32_t(int(v)) * uint32_t(W) + uint32_t(int(u));
    ck[j] = (uint64_t(std::bit_cast<uint32_t>(z)) << 32) | low(c0 + j);
  }
  return cn;
}

#if defined(__AVX2__)
// The constants of one thread's chunk pass (see project()).
struct ChunkPass {
  ViewTransform view;
  float band_lo, band_hi;  // the thread's rows, as floats
  int W, H;
  uint32_t dummy;  // this thread's first slot for culled points
  const uint32_t* carried;  // the keys' payload: the colors or the intensities' bits (null: the index)
  bool intensity;          // carried holds intensities
};

// Lane j of a vector sends a culled point to dummy slot j (+ 8 for the
// second 8 of 16), as the narrow loop's j % kDummySlots (vectors start at
// multiples of 16, or 8).
static_assert(kDummySlots == 16);

// project()'s first pass over a chunk, as chunk_wide (below) does it, 8
// points at a time with AVX2, for CPUs without AVX-512: the same
// operations as chunk_narrow's loops in the same order, so the same pixels
// and keys, and the same interleaving of the scatter, prefetches and
// skipped culled vectors. (Without it, chunk_narrow's loops, and the
// chunk before's minima all after each chunk.) The keys are stored as the
// two words interleaved per 128-bit lane (points 0 1 4 5, then 2 3 6 7) and
// the pixels in that order; a last partial vector in point order.
int chunk_avx2(const Vec3f* pts, int64_t c0, int cn, bool checked, const ChunkPass& c, uint32_t* pix,
               uint64_t* kk, Scatter& s, int& stored_out) {
  Scatter run = s;  // (see Scatter)
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  int stored = 0;
  __m256 R[9], t[3];
  for (int k = 0; k < 9; ++k) R[k] = _mm256_set1_ps(c.view.R[k]);
  for (int k = 0; k < 3; ++k) t[k] = _mm256_set1_ps(c.view.t[k]);
  const __m256i pick_x = _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5), pick_y = _mm256_setr_epi32(1, 4, 7, 2, 5, 0, 3, 6),
                pick_z = _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7);
  const __m256i order = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
  int valid = 0;
  for (int j0 = 0; j0 < cn; j0 += 8) {
    const int n = std::min(8, cn - j0);
    const __m256i live = _mm256_cmpgt_epi32(_mm256_set1_epi32(n), lane);
    // 8 positions (24 floats); x, y, z a register each: lane j's element
    // 3 j + ch lies in one register, at a place no other lane of that
    // channel uses, so two blends and a permute gather them.
    const float* p = &pts[c0 + j0].x;
    __m256 v[3];
    for (int k = 0; k < 3; ++k)
      v[k] = n == 8 ? _mm256_loadu_ps(p + 8 * k)
                    : _mm256_maskload_ps(p + 8 * k, _mm256_cmpgt_epi32(_mm256_set1_epi32(3 * n - 8 * k), lane));
    const __m256 q[3] = {
        _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(v[0], v[1], 0x92), v[2], 0x24), pick_x),
        _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(v[0], v[1], 0x24), v[2], 0x49), pick_y),
        _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(v[0], v[1], 0x49), v[2], 0x92), pick_z)};
    __m256 e[3];
    for (int r = 0; r < 3; ++r)
      e[r] = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(R[3 * r], q[0]), _mm256_mul_ps(R[3 * r + 1], q[1])),
                                         _mm256_mul_ps(R[3 * r + 2], q[2])),
                           t[r]);
    const __m256 x = e[0], y = e[1], z = e[2];
    const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), z);
    const __m256 u =
        _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(c.view.fx), x), inv), _mm256_set1_ps(c.view.cx));
    const __m256 w =
        _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(c.view.fy), y), inv), _mm256_set1_ps(c.view.cy));
    __m256i out;
    int keep = n;  // 0: every lane culled
    if (checked) {
      // Comparisons are false for NaN, so non-finite points are culled.
      __m256 ok = _mm256_cmp_ps(z, _mm256_set1_ps(c.view.near), _CMP_GT_OQ);
      ok = _mm256_and_ps(ok, _mm256_cmp_ps(u, _mm256_setzero_ps(), _CMP_GE_OQ));
      ok = _mm256_and_ps(ok, _mm256_cmp_ps(u, _mm256_set1_ps(c.view.width), _CMP_LT_OQ));
      ok = _mm256_and_ps(ok, _mm256_cmp_ps(w, _mm256_setzero_ps(), _CMP_GE_OQ));
      ok = _mm256_and_ps(ok, _mm256_cmp_ps(w, _mm256_set1_ps(c.view.height), _CMP_LT_OQ));
      // u < fW in float can still round to W when cast; clamp.
      const __m256i px = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_and_ps(ok, u)), _mm256_set1_epi32(c.W - 1));
      const __m256i py = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_and_ps(ok, w)), _mm256_set1_epi32(c.H - 1));
      const __m256 fpy = _mm256_cvtepi32_ps(py);
      __m256 mine = _mm256_and_ps(ok, _mm256_castsi256_ps(live));
      mine = _mm256_and_ps(mine, _mm256_cmp_ps(fpy, _mm256_set1_ps(c.band_lo), _CMP_GE_OQ));
      mine = _mm256_and_ps(mine, _mm256_cmp_ps(fpy, _mm256_set1_ps(c.band_hi), _CMP_LT_OQ));
      out = _mm256_blendv_epi8(_mm256_add_epi32(_mm256_set1_epi32(int32_t(c.dummy + uint32_t(j0 & 15))), lane),
                               _mm256_add_epi32(_mm256_mullo_epi32(py, _mm256_set1_epi32(c.W)), px),
                               _mm256_castps_si256(mine));
      const int bits = _mm256_movemask_ps(mine);
      valid += std::popcount(unsigned(bits));
      keep = bits ? n : 0;
    } else {
      out = _mm256_add_epi32(_mm256_mullo_epi32(_mm256_cvttps_epi32(w), _mm256_set1_epi32(c.W)),
                             _mm256_cvttps_epi32(u));
      valid += n;
    }
    // Keys: depth bits << 32 | point index, color or intensity bits.
    __m256i index = _mm256_add_epi32(_mm256_set1_epi32(int32_t(uint32_t(c0 + j0))), lane);
    if (c.carried) {
      const int32_t* words = reinterpret_cast<const int32_t*>(c.carried + c0 + j0);
      const __m256i cv = n == 8 ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(words))
                                : _mm256_maskload_epi32(words, live);
      if (c.intensity) {  // carried_intensity_bits: any NaN as kNaNBits
        const __m256 f = _mm256_castsi256_ps(cv);
        index = _mm256_blendv_epi8(cv, _mm256_set1_epi32(int32_t(kNaNBits)),
                                   _mm256_castps_si256(_mm256_cmp_ps(f, f, _CMP_UNORD_Q)));
      } else {
        index = _mm256_and_si256(cv, _mm256_set1_epi32(int32_t(kColorBits)));
      }
    }
    const __m256i zb = _mm256_castps_si256(z);
    if (n == 8) {
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(pix + stored), _mm256_permutevar8x32_epi32(out, order));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(kk + stored), _mm256_unpacklo_epi32(index, zb));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(kk + stored + 4), _mm256_unpackhi_epi32(index, zb));
    } else {
      alignas(32) uint32_t o[8], iw[8], zw[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(o), out);
      _mm256_store_si256(reinterpret_cast<__m256i*>(iw), index);
      _mm256_store_si256(reinterpret_cast<__m256i*>(zw), zb);
      for (int j = 0; j < n; ++j) pix[stored + j] = o[j], kk[stored + j] = uint64_t(zw[j]) << 32 | iw[j];
    }
    static_assert(kPrefetchStride == 4);
    run.key_line(uint32_t(_mm256_cvtsi256_si32(out)));
    if (n > 4) run.key_line(uint32_t(_mm_cvtsi128_si32(_mm256_extracti128_si256(out, 1))));
    run.step<8>((j0 & 8) == 0);
    stored += keep;
  }
  s = run;
  stored_out = stored;
  return valid;
}
#endif  // __AVX2__

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN

// project()'s first pass over a chunk of cn points from c0, 16 at a time:
// the same operations in the same order as its loops (no contraction), so
// the same pixels and keys. `checked` as there. After each 16 points it
// prefetches a few lines of the next chunk's positions and payload words
// and the key lines of these 16 pixels, and takes 16 minima of the chunk
// before (see project()), its state in locals: through the lambda that did
// it before, every call read and wrote that state in memory (40-odd scalar
// instructions per 16 points). That and the prefetches and the 16 minima
// unrolled: the projection 3.60 -> 3.10 and 3.41 -> 2.94 ms on the room,
// 0.97 -> 0.86 on lms400 (bench/ab/run; the locals alone 2.91 -> 2.73,
// 3.42 -> 3.11). The pixels and keys of 16 points of which none lands
// (in a unit that needs the tests: 12% of the points the bench path's
// frames transform, about as many of a scan's) are not kept for the
// scatter: the next 16 overwrite them. Their minima would all fall on the
// dummy slots. The projection 0.93 -> 0.82 ms on lms400, 0.57 -> 0.53 on
// bun0, 3.30 -> 3.27 and 3.12 -> 3.05 on the room (bench/ab/run). Returns
// the points that land in the band, and in `stored_out` those kept in pix
// and kk.
int chunk_wide(const Vec3f* pts, int64_t c0, int cn, bool checked, const ChunkPass& c, uint32_t* pix,
               uint64_t* kk, Scatter& s, int& stored_out) {
  Scatter run = s;  // (see Scatter)
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int stored = 0;  // pixels and keys in pix and kk
  __m512 R[9], t[3];
  for (int k = 0; k < 9; ++k) R[k] = _mm512_set1_ps(c.view.R[k]);
  for (int k = 0; k < 3; ++k) t[k] = _mm512_set1_ps(c.view.t[k]);
  int valid = 0;
  for (int j0 = 0; j0 < cn; j0 += 16) {
    const int n = std::min(16, cn - j0);
    const __mmask16 live = wide::first(n);
    // 16 positions (48 floats), then x, y, z a register each.
    __m512 v[3];
    wide::load48(&pts[c0 + j0].x, 3 * n, v);
    const __m512 q[3] = {wide::channel3(v, 0), wide::channel3(v, 1), wide::channel3(v, 2)};
    // Camera space: row r is R[3r] x + R[3r+1] y + R[3r+2] z + t[r].
    __m512 e[3];
    for (int r = 0; r < 3; ++r)
      e[r] = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(R[3 * r], q[0]), _mm512_mul_ps(R[3 * r + 1], q[1])),
                                         _mm512_mul_ps(R[3 * r + 2], q[2])),
                           t[r]);
    const __m512 x = e[0], y = e[1], z = e[2];
    const __m512 inv = _mm512_div_ps(_mm512_set1_ps(1.0f), z);
    const __m512 u =
        _mm512_add_ps(_mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(c.view.fx), x), inv), _mm512_set1_ps(c.view.cx));
    const __m512 w =
        _mm512_add_ps(_mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(c.view.fy), y), inv), _mm512_set1_ps(c.view.cy));
    __m512i out;
    int keep = n;  // 0: every lane culled
    if (checked) {
      // Comparisons are false for NaN, so non-finite points are culled.
      __mmask16 ok = _mm512_cmp_ps_mask(z, _mm512_set1_ps(c.view.near), _CMP_GT_OQ);
      ok = _mm512_mask_cmp_ps_mask(ok, u, _mm512_setzero_ps(), _CMP_GE_OQ);
      ok = _mm512_mask_cmp_ps_mask(ok, u, _mm512_set1_ps(c.view.width), _CMP_LT_OQ);
      ok = _mm512_mask_cmp_ps_mask(ok, w, _mm512_setzero_ps(), _CMP_GE_OQ);
      ok = _mm512_mask_cmp_ps_mask(ok, w, _mm512_set1_ps(c.view.height), _CMP_LT_OQ);
      // u < fW in float can still round to W when cast; clamp.
      const __m512i px = _mm512_min_epi32(_mm512_cvttps_epi32(_mm512_maskz_mov_ps(ok, u)), _mm512_set1_epi32(c.W - 1));
      const __m512i py = _mm512_min_epi32(_mm512_cvttps_epi32(_mm512_maskz_mov_ps(ok, w)), _mm512_set1_epi32(c.H - 1));
      const __m512 fpy = _mm512_cvtepi32_ps(py);
      __mmask16 mine = _mm512_mask_cmp_ps_mask(ok & live, fpy, _mm512_set1_ps(c.band_lo), _CMP_GE_OQ);
      mine = _mm512_mask_cmp_ps_mask(mine, fpy, _mm512_set1_ps(c.band_hi), _CMP_LT_OQ);
      out = _mm512_mask_blend_epi32(mine, _mm512_add_epi32(_mm512_set1_epi32(int32_t(c.dummy)), lane),
                                    _mm512_add_epi32(_mm512_mullo_epi32(py, _mm512_set1_epi32(c.W)), px));
      valid += std::popcount(unsigned(mine));
      keep = mine ? n : 0;
    } else {
      out = _mm512_add_epi32(_mm512_mullo_epi32(_mm512_cvttps_epi32(w), _mm512_set1_epi32(c.W)),
                             _mm512_cvttps_epi32(u));
      valid += n;
    }
    wide::store_epi32(pix + stored, n, out);
    // Keys: depth bits << 32 | point index, color or intensity bits, 8 to a register.
    __m512i index = _mm512_add_epi32(_mm512_set1_epi32(int32_t(uint32_t(c0 + j0))), lane);
    if (c.carried) {
      const __m512i v = wide::load_epi32(c.carried + c0 + j0, n);
      if (c.intensity) {  // carried_intensity_bits: any NaN as kNaNBits
        const __mmask16 nan = _mm512_cmp_ps_mask(_mm512_castsi512_ps(v), _mm512_castsi512_ps(v), _CMP_UNORD_Q);
        index = _mm512_mask_blend_epi32(nan, v, _mm512_set1_epi32(int32_t(kNaNBits)));
      } else {
        index = _mm512_and_si512(v, _mm512_set1_epi32(int32_t(kColorBits)));
      }
    }
    const __m512i zb = _mm512_castps_si512(z);
    for (int h = 0; h < 2; ++h) {
      const __m256i ih = h == 0 ? _mm512_castsi512_si256(index) : _mm512_extracti64x4_epi64(index, 1);
      const __m256i zh = h == 0 ? _mm512_castsi512_si256(zb) : _mm512_extracti64x4_epi64(zb, 1);
      const __m512i key = _mm512_or_si512(_mm512_slli_epi64(_mm512_cvtepu32_epi64(zh), 32), _mm512_cvtepu32_epi64(ih));
      if (n == 16)
        _mm512_storeu_si512(kk + stored + 8 * h, key);
      else
        _mm512_mask_storeu_epi64(kk + stored + 8 * h, __mmask8(live >> (8 * h)), key);
    }
    {
      static_assert(kPrefetchStride == 4);
      const __m128i q = _mm512_castsi512_si128(
          _mm512_permutexvar_epi32(_mm512_setr_epi32(0, 4, 8, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), out));
      run.key_line(uint32_t(_mm_cvtsi128_si32(q)));
      if (n > 4) run.key_line(uint32_t(_mm_extract_epi32(q, 1)));
      if (n > 8) run.key_line(uint32_t(_mm_extract_epi32(q, 2)));
      if (n > 12) run.key_line(uint32_t(_mm_extract_epi32(q, 3)));
    }
    run.step<16>(true);
    stored += keep;
  }
  s = run;
  stored_out = stored;
  return valid;
}

SSVIS_WIDE_END
#endif  // SSVIS_WIDE

// The keys [k0, k1) into depth and index (or color), every pixel written,
// and cleared for the next frame; returns the pixels that hold a point.
size_t resolve_keys(uint64_t* keys, float* depth, uint32_t* index, size_t k0, size_t k1) {
  size_t found = 0;
  for (size_t k = k0; k < k1; ++k) {
    const uint64_t key = keys[k];
    keys[k] = UINT64_MAX;
    const bool has = key != UINT64_MAX;
    depth[k] = has ? std::bit_cast<float>(uint32_t(key >> 32)) : 0.0f;
    index[k] = has ? uint32_t(key) : kNoPoint;
    found += has;
  }
  return found;
}

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
// resolve_keys 16 pixels at a time (the same words): GCC's AVX2 loop split
// each 4 keys' halves with a dozen shuffles, and the resolve took 11% of
// the projection's time (0.30 of 2.67 ms a thread on the bench path).
size_t resolve_keys_wide(uint64_t* keys, float* depth, uint32_t* index, size_t k0, size_t k1) {
  size_t found = 0;
  const __m512i none = _mm512_set1_epi64(-1);
  const __m512i hi = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
  const __m512i lo = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  size_t k = k0;
  for (; k + 16 <= k1; k += 16) {
    const __m512i a = _mm512_loadu_si512(keys + k), b = _mm512_loadu_si512(keys + k + 8);
    _mm512_storeu_si512(keys + k, none);
    _mm512_storeu_si512(keys + k + 8, none);
    const __mmask16 has = __mmask16(_mm512_cmpneq_epi64_mask(a, none) | (_mm512_cmpneq_epi64_mask(b, none) << 8));
    // Empty pixels: depth 0 (the zero bits), index kNoPoint.
    _mm512_storeu_si512(depth + k, _mm512_maskz_permutex2var_epi32(has, a, hi, b));
    _mm512_storeu_si512(index + k, _mm512_mask_mov_epi32(_mm512_set1_epi32(int(kNoPoint)), has, _mm512_permutex2var_epi32(a, lo, b)));
    found += size_t(std::popcount(unsigned(has)));
  }
  return found + resolve_keys(keys, depth, index, k, k1);
}
SSVIS_WIDE_END
#endif

}  // namespace

ViewTransform view_transform(const PointCloud& cloud, const Camera& camera) {
  // Fold the cloud's offset into the translation (in double), then work in
  // float relative to the offset.
  ViewTransform v{};
  const Mat4d& m = camera.world_to_camera;
  for (int r = 0; r < 3; ++r) {
    double tr = m[r * 4 + 3];
    for (int c = 0; c < 3; ++c) {
      v.R[r * 3 + c] = float(m[r * 4 + c]);
      tr += m[r * 4 + c] * cloud.offset[c];
    }
    v.t[r] = float(tr);
  }
  v.fx = float(camera.fx), v.fy = float(camera.fy);
  v.cx = float(camera.cx), v.cy = float(camera.cy);
  v.near = std::max(float(camera.near), 0.0f);  // z > near >= 0 (PointImage::depth); NaN stays NaN: all culled
  v.width = float(camera.width), v.height = float(camera.height);
  return v;
}

// The side planes pass through the eye: fx x + cx z >= 0 is "right of the
// left edge", and so on. Each test is linear, so testing the 8 corners
// suffices.
namespace {
bool corners_in_view(const Corners& q, const ViewTransform& v) {
  int any_front = 0, any_l = 0, any_r = 0, any_t = 0, any_b = 0;
#pragma omp simd reduction(| : any_front, any_l, any_r, any_t, any_b)
  for (int c = 0; c < 8; ++c) {
    const float x = q.x[c], y = q.y[c], z = q.z[c];
    any_front |= int(z > v.near);
    any_l |= int(v.fx * x + v.cx * z >= 0);
    any_r |= int(v.fx * x + v.cx * z < v.width * z);
    any_t |= int(v.fy * y + v.cy * z >= 0);
    any_b |= int(v.fy * y + v.cy * z < v.height * z);
  }
  return any_front && any_l && any_r && any_t && any_b;
}

bool corners_inside(const Corners& q, const ViewTransform& v) {
  const float zmin = 2.0f * v.near + 1e-3f;
  int inside = 1;
#pragma omp simd reduction(& : inside)
  for (int c = 0; c < 8; ++c) {
    const float x = q.x[c], y = q.y[c], z = q.z[c];
    const float u = v.fx * x / z + v.cx, w = v.fy * y / z + v.cy;
    inside &= int(z > zmin) & int(u >= 2.0f) & int(u <= v.width - 2.0f) & int(w >= 2.0f) & int(w <= v.height - 2.0f);
  }
  return inside != 0;
}

// From the 8 corners' projections, 2 rows wider for rounding; the whole
// image when a corner is not in front of the eye (the projection of the box
// is then not bounded by its corners') or projects to a row that is not
// finite (a box with an infinite bound).
void corners_rows(const Corners& q, const ViewTransform& v, int H, int& lo, int& hi) {
  int front = 1;
  float r[8];
#pragma omp simd reduction(& : front)
  for (int c = 0; c < 8; ++c) {
    front &= int(q.z[c] > 0);
    r[c] = v.fy * q.y[c] / q.z[c] + v.cy;
  }
  float vmin = INFINITY, vmax = -INFINITY;
  bool finite = true;
  for (int c = 0; c < 8; ++c) {
    vmin = std::min(vmin, r[c]), vmax = std::max(vmax, r[c]);
    finite &= std::isfinite(r[c]);
  }
  if (!front || !finite) {
    lo = 0, hi = H - 1;
    return;
  }
  // Clamped in float first: a corner just in front of the eye can project
  // far beyond any int.
  lo = int(std::clamp(std::floor(vmin) - 2.0f, 0.0f, float(H)));
  hi = int(std::clamp(std::floor(vmax) + 2.0f, -1.0f, float(H - 1)));
}
}  // namespace

bool box_in_view(const std::array<float, 6>& b, const ViewTransform& v) {
  return corners_in_view(corners_in_camera(b, v), v);
}

bool group_in_view(const std::array<float, 6>& b, const ViewTransform& v) {
  float m = 0;
  for (int k = 0; k < 3; ++k) {
    if (!(b[size_t(k)] <= b[size_t(k) + 3])) return false;  // empty: no point with finite bounds
    m = std::max({m, std::abs(b[size_t(k)]), std::abs(b[size_t(k) + 3]), std::abs(v.t[k])});
  }
  // An infinite coordinate (a point at +-inf on one axis) bounds nothing:
  // the box's runs are tested one by one.
  if (!std::isfinite(m)) return true;
  m = 1e-4f * (1.0f + m);
  const std::array<float, 6> w{b[0] - m, b[1] - m, b[2] - m, b[3] + m, b[4] + m, b[5] + m};
  return box_in_view(w, v);
}

bool box_inside(const std::array<float, 6>& b, const ViewTransform& v) {
  return corners_inside(corners_in_camera(b, v), v);
}

namespace {
// Finer run f of the batch [first, end): its first point and its end.
std::array<int64_t, 2> fine_run(int64_t first, int64_t end, int64_t fine_size, int64_t f) {
  const int64_t a = std::min(end, first + f * fine_size);
  return {a, std::min(end, a + fine_size)};
}
}  // namespace

PointBatches make_batches(const PointCloud& cloud, size_t size, bool fine) {
  PointBatches b;
  b.size = std::max<size_t>(1, size);
  b.fine_size = (b.size + kFineRuns - 1) / kFineRuns;
  const size_t n = cloud.size(), nb = (n + b.size - 1) / b.size;
  b.bounds.resize(nb);
  b.finite.resize(nb);
  if (fine) {
    b.fine_bounds.resize(nb * kFineRuns);
    b.fine_finite.resize(nb * kFineRuns);
  }
#pragma omp parallel for schedule(static)
  for (int64_t k = 0; k < int64_t(nb); ++k) {
    const size_t end = std::min(n, size_t(k + 1) * b.size);
    std::array<float, 6> bb{INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    bool finite = true;
    for (size_t f = 0; f < kFineRuns; ++f) {
      const auto [i0, i1] = fine_run(k * int64_t(b.size), int64_t(end), int64_t(b.fine_size), int64_t(f));
      std::array<float, 6> fb{INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
      bool ff = true;
      for (size_t i = size_t(i0); i < size_t(i1); ++i) {
        const Vec3f p = cloud.positions[i];
        // std::min and std::max keep the bound when p is NaN.
        fb[0] = std::min(fb[0], p.x), fb[1] = std::min(fb[1], p.y), fb[2] = std::min(fb[2], p.z);
        fb[3] = std::max(fb[3], p.x), fb[4] = std::max(fb[4], p.y), fb[5] = std::max(fb[5], p.z);
        ff &= int(std::isfinite(p.x)) & int(std::isfinite(p.y)) & int(std::isfinite(p.z));
      }
      for (int c = 0; c < 3; ++c) bb[c] = std::min(bb[c], fb[c]), bb[c + 3] = std::max(bb[c + 3], fb[c + 3]);
      finite &= ff;
      if (fine) {
        b.fine_bounds[size_t(k) * kFineRuns + f] = fb;
        b.fine_finite[size_t(k) * kFineRuns + f] = ff ? 1 : 0;
      }
    }
    b.bounds[size_t(k)] = bb;
    b.finite[size_t(k)] = finite ? 1 : 0;
  }
  const size_t ng = (nb + kGroupRuns - 1) / kGroupRuns;
  b.group_bounds.assign(ng, {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY});
  b.group_finite.assign(ng, 1);
  for (size_t k = 0; k < nb; ++k) {
    auto& gb = b.group_bounds[k / kGroupRuns];
    for (size_t c = 0; c < 3; ++c)
      gb[c] = std::min(gb[c], b.bounds[k][c]), gb[c + 3] = std::max(gb[c + 3], b.bounds[k][c + 3]);
    b.group_finite[k / kGroupRuns] &= b.finite[k];
  }
  return b;
}

void box_rows(const std::array<float, 6>& b, const ViewTransform& v, int H, int& lo, int& hi) {
  corners_rows(corners_in_camera(b, v), v, H, lo, hi);
}

void project(const PointCloud& cloud, const Camera& camera, PointImage& out,
             ProjectStats* stats, const PointBatches* batches, Payload payload) {
  const int W = camera.width, H = camera.height;
  if (payload == Payload::Color && !cloud.has_color())
    fail_usage("project: a color payload needs a cloud with colors (this one has none)");
  if (payload == Payload::Intensity && !cloud.has_intensity())
    fail_usage("project: an intensity payload needs a cloud with intensities (this one has none)");
  out.payload = payload;
  // The keys' payload: the point's index, or its color or intensity (read
  // with the positions: the fill then needs no gather of them).
  const uint32_t* carried = carried_words(cloud, payload);

  const ViewTransform view = view_transform(cloud, camera);
  const Vec3f* pts = cloud.positions.data();
  const int64_t n = int64_t(cloud.size());

  // Work units: the batches in view with the rows their points can reach
  // (the box tests in parallel, slots per batch, then compacted in order),
  // or without batches all points and all rows. A batch in view that needs
  // the per-point tests (it crosses the view's edge, or holds a non-finite
  // point) is split into its finer runs, each tested again: fewer points
  // tested one by one (1.16M -> 0.54M a frame on the bench path), fewer
  // transformed (3.17M -> 2.81M; the finer runs out of view are skipped)
  // and the projection 6-9% faster (`ssvis bench`, alternating runs: 4.09
  // -> 3.83 ms). Splitting batches that reach across many rows too (fewer
  // points projected by both threads) was no faster: the finer units cost
  // about what they saved.
  std::vector<std::array<int64_t, 5>>& units = out.units;  // first, end, row lo, row hi, inside
  units.clear();
  if (batches) {
    const int64_t bs = int64_t(batches->size), nb = int64_t(batches->bounds.size());
    const int64_t fs = int64_t(batches->fine_size);
    const bool fine = fs > 0 && batches->fine_bounds.size() == size_t(nb) * kFineRuns;
    constexpr int64_t F = int64_t(kFineRuns);
    // Batch b's box tests in slot b; a batch in view that is not wholly
    // inside is split: its finer runs' tests in fine_rows[b F .. b F + F).
    std::vector<std::array<int64_t, 5>>& slots = out.unit_slots;
    std::vector<std::array<int32_t, 3>>& fine_rows = out.fine_rows;  // lo, hi, inside
    slots.resize(size_t(nb));
    if (fine) fine_rows.resize(size_t(nb * F));
    // The three box tests on one transform of the box's corners.
    auto rows_of = [&](const std::array<float, 6>& box, bool finite, int& lo, int& hi) {
      lo = 0, hi = -1;
      const Corners q = corners_in_camera(box, view);
      if (!corners_in_view(q, view)) return false;
      corners_rows(q, view, H, lo, hi);
      return lo <= hi && finite && corners_inside(q, view);
    };
    // The groups of batches first: a group out of view skips its batches'
    // tests, and in a group wholly inside (and finite) each batch needs only
    // its rows (its points all land, as the group's do).
    const int64_t G = int64_t(kGroupRuns);
    const bool grouped = batches->group_bounds.size() == size_t((nb + G - 1) / G);
    const int64_t ng = grouped ? (nb + G - 1) / G : nb;
#pragma omp parallel for schedule(dynamic, 4)
    for (int64_t g = 0; g < ng; ++g) {
      const int64_t b0 = grouped ? g * G : g, b1 = grouped ? std::min(nb, b0 + G) : g + 1;
      bool group_in = true, group_inside = false;
      if (grouped) {
        const auto& gb = batches->group_bounds[size_t(g)];
        group_in = group_in_view(gb, view);
        group_inside = group_in && batches->group_finite[size_t(g)] && box_inside(gb, view);
      }
      for (int64_t b = b0; b < b1; ++b) {
        const int64_t i0 = b * bs, i1 = std::min(n, i0 + bs);
        int lo = 0, hi = -1;
        bool inside = false;
        if (group_inside) {
          box_rows(batches->bounds[size_t(b)], view, H, lo, hi);
          inside = lo <= hi;
        } else if (group_in) {
          inside = rows_of(batches->bounds[size_t(b)], batches->finite[size_t(b)], lo, hi);
        }
        slots[size_t(b)] = {i0, i1, lo, hi, inside};
        if (!fine || lo > hi || inside) continue;  // out of view, or no tests needed
        for (int64_t f = 0; f < F; ++f) {
          const size_t k = size_t(b * F + f);
          int flo, fhi;
          const bool fin = rows_of(batches->fine_bounds[k], batches->fine_finite[k], flo, fhi);
          fine_rows[k] = {flo, fhi, fin};
        }
      }
    }
    for (int64_t b = 0; b < nb; ++b) {
      const auto& slot = slots[size_t(b)];
      if (slot[2] > slot[3]) continue;  // out of view
      if (!fine || slot[4]) {
        units.push_back(slot);
        continue;
      }
      for (int64_t f = 0; f < F; ++f) {
        const auto& r = fine_rows[size_t(b * F + f)];
        const auto [f0, f1] = fine_run(slot[0], slot[1], fs, f);
        if (r[0] <= r[1] && f0 < f1) units.push_back({f0, f1, r[0], r[1], r[2]});
      }
    }
  } else if (n > 0) {
    units.push_back({0, n, 0, H - 1, 0});
  }

  // Each thread owns a band of rows: it projects every unit that reaches
  // its band and keeps only the points that land in it, so each pixel has
  // one writer (plain loads and stores, no atomics, no per-thread copies
  // of the image to merge) and the nearest point wins whatever the thread
  // count or the bands. Bands take about equal cost: each unit's points
  // spread evenly over the rows it can reach, each row weighed by the time
  // a point took in the band it was in last frame (relative to the mean;
  // 1 on a first frame or when the height or the thread count changed). On
  // the bench path the threads' times were 2.7 and 3.8 ms with units
  // counted at their middle rows and no weights.
  const int T = std::max(1, std::min({omp_get_max_threads(), H, kProjectThreads}));
  std::vector<int>& band = out.band_rows;
  const bool rated = out.band_rate.size() == size_t(T) && band.size() == size_t(T) + 1 && band.back() == H;
  std::vector<double>& rows = out.row_points;
  std::vector<double>& cost = out.row_cost;
  rows.assign(size_t(H) + 1, 0.0);  // first the change of points per row, at each unit's first row and after its last
  cost.resize(size_t(H) + 1);
  // The units that reach each row, the same way (exact, in integers): no
  // point lands on a row that none reaches (box_rows), so its keys stay
  // clear and the resolve below writes its depth and index without reading
  // them (around a scan, most rows).
  std::vector<int>& reach = out.row_units;
  reach.assign(size_t(H) + 1, 0);
  for (const auto& unit : units) {
    const double r = double(unit[1] - unit[0]) / double(unit[3] - unit[2] + 1);
    rows[size_t(unit[2])] += r;
    rows[size_t(unit[3]) + 1] -= r;
    ++reach[size_t(unit[2])];
    --reach[size_t(unit[3]) + 1];
  }
  for (int y = 1; y <= H; ++y) reach[size_t(y)] += reach[size_t(y) - 1];
  {
    double per_row = 0, points = 0, weighed = 0;
    for (int y = 0, k = 0; y < H; ++y) {
      per_row += rows[size_t(y)];
      while (rated && y >= band[size_t(k) + 1]) ++k;
      rows[size_t(y)] = points, cost[size_t(y)] = weighed;  // of the rows above y
      const double p = std::max(0.0, per_row);
      points += p;
      weighed += p * (rated ? out.band_rate[size_t(k)] : 1.0);
    }
    rows[size_t(H)] = points, cost[size_t(H)] = weighed;
  }
  band.assign(size_t(T) + 1, H);
  band[0] = 0;
  for (int k = 1; k < T; ++k)
    band[size_t(k)] = int(std::lower_bound(cost.begin(), cost.end(), cost.back() * k / T) - cost.begin());
  for (int k = 1; k <= T; ++k) band[size_t(k)] = std::max(band[size_t(k)], band[size_t(k) - 1]);
  std::array<double, kProjectThreads> seconds{};  // each band's, measured below
  int ran = 0;  // threads that ran

  // kDummySlots slots per thread past the image take its culled points.
  // The key image is left clear by the frame before (its resolve clears
  // what it reads): cleared here only on a first frame, a new number of
  // slots (a new shape with as many needs none) or after a frame that did
  // not end. (In a driver alternating this with a clear each frame, the
  // projection's mean 4.09 -> 4.02 ms, 4.13 -> 3.98, 4.08 -> 3.97.)
  const size_t key_slots = size_t(W) * size_t(H) + size_t(kProjectThreads) * kDummySlots;
  const bool clear = out.keys_clear && out.key.data.size() == key_slots;
  out.keys_clear = false;
  out.key.width = W, out.key.height = H;
  out.key.data.resize(key_slots);
  out.depth.reshape(W, H);
  out.index.reshape(W, H);
  size_t landed = 0, pixels = 0;
  // The scatter's order (PointImage::ScatterOrder). Round the quarters
  // always, against in order (bench/ab/run): the room seen whole, 10M
  // points at its default framing, projected in 7.45 -> 6.93 and 7.34 ->
  // 6.84 ms; the bench path inside it 2.35 -> 2.55 and 2.50 -> 2.61 (the
  // key lines, which come from memory there, are then read in another
  // order than they were prefetched in). Chosen by the last frame's points
  // a pixel (Auto): the room seen whole 7.41 -> 6.65, 7.62 -> 6.22 and
  // 7.14 -> 6.35; the bench path 2.49 -> 2.49 (it stays in order).
  using Order = PointImage::ScatterOrder;
  const bool quarters = out.scatter_order == Order::Quarters ||
                        (out.scatter_order == Order::Auto && out.points_per_pixel >= kDenseScatter);
#if SSVIS_WIDE
  const bool wide = wide_simd();  // the chunks' first pass 16 points at a time
#endif
#pragma omp parallel num_threads(T) reduction(+ : landed, pixels)
  {
    const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
    // With fewer threads than asked, the last one takes the rest.
    const int r0 = band[size_t(tid)], r1 = tid == nt - 1 ? H : band[size_t(tid) + 1];
    uint64_t* keys = out.key.data.data();
    const uint32_t dummy = uint32_t(W) * uint32_t(H) + uint32_t(tid) * kDummySlots;
    if (!clear) {
      std::fill(keys + size_t(r0) * size_t(W), keys + size_t(r1) * size_t(W), UINT64_MAX);
      if (tid == 0)  // the slots of threads that do not run stay clear too
        std::fill(keys + size_t(W) * size_t(H), keys + out.key.data.size(), UINT64_MAX);
#pragma omp barrier
    }
    const double start = omp_get_wtime();
    const float band_lo = float(r0), band_hi = float(r1);
#if defined(__AVX2__)
    const ChunkPass pass{view, band_lo, band_hi, W, H, dummy, carried, payload == Payload::Intensity};
#endif
    // Chunks of points: a branch-free pass (vectorized) computes each
    // point's pixel, or one of this thread's dummy slots when it is culled
    // or lands outside the band, into one of two buffers; the minima of
    // the chunk before, in the other buffer, are taken 16 points per 16
    // transformed (chunk_wide, AVX-512) or 8 per 8 (chunk_avx2), so that
    // the scatter's read-min-write chains and the transform's arithmetic
    // overlap (the projection 3.6 -> 3.4 ms with AVX-512; with AVX2, against
    // GCC's vectorized loops and the minima after each chunk, 4.11 -> 3.20
    // ms; in blocks of 16 or 64, GCC's loops ran slower), or in a portable
    // build after each chunk. The minima do not depend on the order they are
    // taken in. The key lines of this chunk's pixels are prefetched too,
    // every 4th point's (neighbours mostly share a line): they are read a
    // chunk later (in the kernels per 16 or 8 points; in a portable build
    // after the chunk). Without, the scatter's
    // loads waited on the key image (41% of chunk_wide's samples on the
    // compare after the load). In a driver that alternated the two frame
    // by frame on the bench path, the projection's mean 4.59 -> 4.20 ms
    // (every 2nd point 4.41, 8th 4.25); in another run 4.41 -> 4.02 (every
    // 8th 4.08, 16th 4.19); in faster minutes 3.41 -> 3.11 and 3.32 -> 3.25.
    // The seventh round's prefetch, each point's line 32 points ahead in the
    // same chunk, was slower.
    uint32_t pix[2][kChunk];
    uint64_t kk[2][kChunk];
    int cur = 0;  // the buffer of the chunk being transformed
    // The next chunk's positions still to prefetch (see below), a few lines
    // per 16 points, and their payload words (colors or intensities), a
    // line for each 4 of positions (a word a point: 4 bytes to the
    // positions' 12). Without, the load of the words took 9% of
    // chunk_wide's samples; in a driver alternating the two frame by frame,
    // the projection 3.11 -> 2.88 ms and 3.18 -> 2.97 (a line for each 2:
    // the same).
    Scatter st{keys};
    auto stream_all = [&] {
      for (; st.ahead < st.ahead_end; st.ahead += 64) __builtin_prefetch(st.ahead, 0, 3);
      for (; st.words_ahead < st.words_end; st.words_ahead += 64) __builtin_prefetch(st.words_ahead, 0, 3);
    };
    auto reaches_band = [&](size_t u) { return !(units[u][3] < r0 || units[u][2] >= r1); };
    for (size_t u = 0; u < units.size(); ++u) {
      const auto& unit = units[u];
      if (!reaches_band(u)) continue;
      // The next unit this thread takes (for the prefetch below).
      size_t next = u + 1;
      while (next < units.size() && !reaches_band(next)) ++next;
      // A unit well inside the view and within the band needs no tests:
      // every point lands on a pixel of this band (box_inside, box_rows).
      const bool checked = !(unit[4] && unit[2] >= r0 && unit[3] < r1);
      for (int64_t c0 = unit[0]; c0 < unit[1]; c0 += kChunk) {
        const int cn = int(std::min<int64_t>(kChunk, unit[1] - c0));
        // The points of this thread's next chunk (in this unit or the
        // next), into the cache while this one is transformed and the
        // one before scattered (the stream would stall otherwise). With
        // AVX-512 a few lines per 16 points (chunk_wide): all at once here,
        // the prefetches filled the queue of misses and the transform
        // waited behind them (41% of the samples of project()'s own code
        // on the loop's add): the projection 3.00 -> 2.84 ms (median) and
        // 3.64 -> 3.52 in a driver alternating the two frame by frame (2
        // lines a take 3.49, 3 lines 3.49, 8 lines 3.55); whole frames
        // alternating, 8.34 -> 8.09 and 8.32 -> 8.15 ms (their projection
        // 3.23 -> 3.04, 3.27 -> 3.08). A portable build prefetches them all
        // at once, here.
        {
          int64_t a0 = c0 + kChunk, a1 = unit[1];
          if (a0 >= unit[1]) {
            const bool more = next < units.size();
            a0 = more ? units[next][0] : 0, a1 = more ? units[next][1] : 0;
          }
          a1 = std::min(a1, a0 + kChunk);
          stream_all();  // what is left of the chunk before's
          st.ahead = reinterpret_cast<const char*>(pts + a0), st.ahead_end = reinterpret_cast<const char*>(pts + a1);
          if (carried)
            st.words_ahead = reinterpret_cast<const char*>(carried + a0),
            st.words_end = reinterpret_cast<const char*>(carried + a1);
#if !defined(__AVX2__)
          stream_all();  // (the kernels take a few lines per 8 or 16 points)
#endif
        }
        uint32_t* const cp = pix[cur];
        uint64_t* const ck = kk[cur];
        int valid = 0, stored = cn;  // the points that land, and those in the buffers to scatter
#if SSVIS_WIDE
        if (wide)
          valid = chunk_wide(pts, c0, cn, checked, pass, cp, ck, st, stored);
        else
#endif
#if defined(__AVX2__)
          valid = chunk_avx2(pts, c0, cn, checked, pass, cp, ck, st, stored);
#else
        {
          if (payload == Payload::Color)
            valid = chunk_narrow<Payload::Color>(pts, carried, c0, cn, checked, view, band_lo, band_hi, W, H, dummy, cp, ck);
          else if (payload == Payload::Intensity)
            valid = chunk_narrow<Payload::Intensity>(pts, carried, c0, cn, checked, view, band_lo, band_hi, W, H, dummy,
                                                     cp, ck);
          else
            valid = chunk_narrow<Payload::Index>(pts, carried, c0, cn, checked, view, band_lo, band_hi, W, H, dummy, cp,
                                                 ck);
          for (int f = 0; f < cn; f += kPrefetchStride) __builtin_prefetch(keys + cp[f], 1, 3);
        }
#endif
        landed += size_t(valid);
        st.take_rest();  // the chunk before (all of it in a portable build, its rest in the kernels)
        st.pix = cp, st.kk = ck, st.pending = stored, st.taken = 0, st.quarter = quarters ? stored / 4 : 0;
        cur ^= 1;
      }
    }
    st.take_rest();  // the last chunk
    std::fill(keys + dummy, keys + dummy + kDummySlots, UINT64_MAX);  // the culled points' slots hold no point
    // Resolve the band's keys into depth and index or color (every pixel
    // written, so the images need no clearing), and clear them for the
    // next frame. The bands cover every row, so the whole image is clear
    // after the frame, whatever the next frame's bands.
    size_t found = 0;
    float* const depth = out.depth.data.data();
    uint32_t* const index = out.index.data.data();
    for (int y = r0; y < r1; ++y) {
      const size_t k0 = size_t(y) * size_t(W), k1 = k0 + size_t(W);
      if (reach[size_t(y)] != 0) {
#if SSVIS_WIDE
        if (wide) {
          found += resolve_keys_wide(keys, depth, index, k0, k1);
          continue;
        }
#endif
        found += resolve_keys(keys, depth, index, k0, k1);
        continue;
      }
      // No unit reaches the row: its keys are clear.
      std::fill(depth + k0, depth + k1, 0.0f);
      std::fill(index + k0, index + k1, kNoPoint);
    }
    pixels += found;
    seconds[size_t(tid)] = omp_get_wtime() - start;
    if (tid == 0) ran = nt;
  }

  out.keys_clear = true;
  out.points_per_pixel = pixels ? double(landed) / double(pixels) : 0.0;

  // Each band's time per point, relative to the frame's: the next frame's
  // row weights. Bounded, so that one preempted thread does not starve its
  // band next frame.
  out.band_rate.clear();
  if (ran == T && T > 1) {
    double all_seconds = 0;
    for (int k = 0; k < T; ++k) all_seconds += seconds[size_t(k)];
    const double mean = all_seconds / std::max(1e-300, rows[size_t(H)]);
    if (mean > 0) {
      out.band_rate.resize(size_t(T));
      for (int k = 0; k < T; ++k) {
        const double points = rows[size_t(band[size_t(k) + 1])] - rows[size_t(band[size_t(k)])];
        const double rate = points > 0 ? seconds[size_t(k)] / points / mean : 1.0;
        out.band_rate[size_t(k)] = std::clamp(rate, 0.25, 4.0);
      }
    }
  }

  if (stats) {
    stats->points_in = size_t(n);
    stats->culled = size_t(n) - landed;
    stats->projected = landed;
    stats->pixels = pixels;
    stats->scattered_by_quarters = quarters;
  }
}

}  // namespace ssvis
