// Stage 6: the final color, with optional eye-dome lighting (Boucheny 2009,
// "Interactive scientific visualization of large datasets: towards a
// perceptive-based approach", PhD thesis; as used in CloudCompare and Potree).
#include <omp.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "ssvis/stages.hpp"
#include "wide.hpp"

namespace ssvis {

namespace {

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
// pixel_albedo's words for the n pixels from `index`: the colors, or the
// intensities mapped as there (std::clamp's comparisons, so the same bits),
// gathered 16 at a time; 0 for pixels with no point (never read). The whole
// loop in here: called once per 16 pixels from the AVX2 code, it ran at
// half the speed.
void albedo_words_wide(const uint32_t* index, int64_t n, const void* base, bool color, float imin, float iscale,
                       uint32_t* word) {
#pragma omp parallel for schedule(static)
  for (int64_t i0 = 0; i0 < n; i0 += 16) {
    const int m = int(std::min<int64_t>(16, n - i0));
    const __m512i idx = wide::load_epi32(index + i0, m);
    const __mmask16 has = _mm512_mask_cmpneq_epi32_mask(wide::first(m), idx, _mm512_set1_epi32(int32_t(kNoPoint)));
    const __m512i v = _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), has, idx, base, 4);
    if (color) {
      wide::store_epi32(word + i0, m, v);
      continue;
    }
    const __m512 g =
        _mm512_mul_ps(_mm512_sub_ps(_mm512_castsi512_ps(v), _mm512_set1_ps(imin)), _mm512_set1_ps(iscale));
    const __m512 one = _mm512_set1_ps(1.0f);
    __m512 c = _mm512_mask_blend_ps(_mm512_cmp_ps_mask(one, g, _CMP_LT_OQ), g, one);  // 1 < g ? 1 : g
    c = _mm512_mask_blend_ps(_mm512_cmp_ps_mask(g, _mm512_setzero_ps(), _CMP_LT_OQ), c,
                             _mm512_setzero_ps());  // g < 0 ? 0 : that
    wide::store_epi32(word + i0, m, _mm512_maskz_mov_epi32(has, _mm512_castps_si512(c)));
  }
}
SSVIS_WIDE_END
#endif  // SSVIS_WIDE

}  // namespace

void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float imin, float imax, Image<Vec3f>& out) {
  const int W = points.index.width, H = points.index.height;
  out.resize(W, H, Vec3f{});
  const int64_t n = int64_t(W) * H;
  const float iscale = imax > imin ? 1.0f / (imax - imin) : 0.0f;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const uint32_t idx = points.index.data[i];
    if (idx == kNoPoint) continue;
    Vec3f a{0.8f, 0.8f, 0.8f};
    if (source == AlbedoSource::Color) {
      const uint32_t c = cloud.colors[idx];
      a = decode_color(c);
    } else if (source == AlbedoSource::Intensity) {
      const float g = std::clamp((cloud.intensity[idx] - imin) * iscale, 0.0f, 1.0f);
      a = Vec3f{g, g, g};
    }
    out.data[i] = a;
  }
}

void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float imin, float imax, PixelAlbedo& out) {
  const int W = points.index.width, H = points.index.height;
  out.source = source;
  if (source == AlbedoSource::Gray) return;  // one gray: no words (nor their memory)
  out.word.reshape(W, H);  // only pixels with a point are read
  const int64_t n = int64_t(W) * H;
  const float iscale = imax > imin ? 1.0f / (imax - imin) : 0.0f;
  const uint32_t* index = points.index.data.data();
  uint32_t* word = out.word.data.data();
#if SSVIS_WIDE
  if (wide_simd()) {
    // 16 pixels a gather instruction: twice as fast as one load a pixel
    // (the fetches are cache misses; more of them in flight).
    const void* base = source == AlbedoSource::Color ? static_cast<const void*>(cloud.colors.data())
                                                     : static_cast<const void*>(cloud.intensity.data());
    albedo_words_wide(index, n, base, source == AlbedoSource::Color, imin, iscale, word);
    return;
  }
#endif
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const uint32_t idx = index[i];
    if (idx == kNoPoint) continue;
    if (source == AlbedoSource::Color) {
      word[i] = cloud.colors[idx];
    } else {
      const float g = std::clamp((cloud.intensity[idx] - imin) * iscale, 0.0f, 1.0f);
      word[i] = std::bit_cast<uint32_t>(g);
    }
  }
}

namespace {

uint8_t to8(float v) { return uint8_t(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); }

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN

// Byte shuffles that interleave 16 pixels' r, g, b bytes into 48: output
// byte e (of register e / 16) is pixel e / 3's channel e % 3, taken from
// that channel's register (0x80: zero from the others).
constexpr std::array<std::array<std::array<uint8_t, 16>, 3>, 3> kRgbBytes = [] {
  std::array<std::array<std::array<uint8_t, 16>, 3>, 3> t{};
  for (int ch = 0; ch < 3; ++ch)
    for (int k = 0; k < 3; ++k)
      for (int p = 0; p < 16; ++p) {
        const int e = 16 * k + p;
        t[size_t(ch)][size_t(k)][size_t(p)] = e % 3 == ch ? uint8_t(e / 3) : uint8_t(0x80);
      }
  return t;
}();

// A row without lighting, 16 pixels at a time: to8(bg (1 - w) + a w) per
// channel as the per-pixel loop computes it (the same operations, so the
// same bytes), the background where w is not above 0.
void shade_row_wide(const float* weight, const Vec3f* color, const float bg[3], Rgb8 background, int W,
                    Rgb8* out) {
  const float* c = &color->x;
  const uint8_t bgc[3] = {background.r, background.g, background.b};
  for (int x0 = 0; x0 < W; x0 += 16) {
    const int n = std::min(16, W - x0);
    const __mmask16 in_row = wide::first(n);
    const __m512 w = wide::load_ps(weight + x0, n);
    const __mmask16 lit = _mm512_mask_cmp_ps_mask(in_row, w, _mm512_setzero_ps(), _CMP_GT_OQ);
    __m512 v[3];  // r g b r g b ...
    wide::load48(c + 3 * size_t(x0), 3 * n, v);
    const __m512 one_minus_w = _mm512_sub_ps(_mm512_set1_ps(1.0f), w);
    __m128i bytes[3];
    for (int ch = 0; ch < 3; ++ch) {
      const __m512 a = wide::channel3(v, ch);
      const __m512 mixed = _mm512_add_ps(_mm512_mul_ps(_mm512_set1_ps(bg[ch]), one_minus_w), _mm512_mul_ps(a, w));
      // to8: clamp(v x 255 + 0.5, 0, 255), truncated.
      const __m512 t = _mm512_add_ps(_mm512_mul_ps(mixed, _mm512_set1_ps(255.0f)), _mm512_set1_ps(0.5f));
      const __m512 clamped = _mm512_min_ps(_mm512_max_ps(t, _mm512_setzero_ps()), _mm512_set1_ps(255.0f));
      const __m512i q = _mm512_mask_blend_epi32(lit, _mm512_set1_epi32(bgc[ch]), _mm512_cvttps_epi32(clamped));
      bytes[ch] = _mm512_cvtepi32_epi8(q);
    }
    uint8_t* dst = &out[x0].r;
    for (int k = 0; k < 3; ++k) {
      __m128i o = _mm_setzero_si128();
      for (int ch = 0; ch < 3; ++ch)
        o = _mm_or_si128(o, _mm_shuffle_epi8(bytes[ch], _mm_loadu_si128(reinterpret_cast<const __m128i*>(
                                                            kRgbBytes[size_t(ch)][size_t(k)].data()))));
      wide::store_epi8(dst + 16 * k, 3 * n - 16 * k, o);
    }
  }
}

SSVIS_WIDE_END
#endif  // SSVIS_WIDE

}  // namespace

void shade(const FilledImage& f, const ShadeOptions& o, Image<float>& log_depth, Image<Rgb8>& out) {
  const int W = f.depth.width, H = f.depth.height;
  out.reshape(W, H);
  const float bg[3] = {o.background.r / 255.0f, o.background.g / 255.0f, o.background.b / 255.0f};
  const int r = std::max(1, o.edl_radius);
  const int dx[8] = {-r, 0, r, r, r, 0, -r, -r};
  const int dy[8] = {-r, -r, -r, 0, r, r, r, 0};
  constexpr int kRow[8] = {0, 0, 0, 1, 2, 2, 2, 1};  // sector s's row: y - r, y, y + r
  const float strength = float(o.edl_strength);
  // Eye-dome lighting takes log2 of each depth once (NaN where unfilled),
  // not once per neighbour, into a ring of the 2r + 1 rows around the row
  // being shaded: each thread shades a contiguous block of rows with a ring
  // of its own, so the log depths never take a whole image.
  const int ring_rows = 2 * r + 1;
  const int T = std::max(1, std::min(omp_get_max_threads(), H));
  if (o.edl) log_depth.reshape(W, T * ring_rows);
#if SSVIS_WIDE
  const bool wide = !o.edl && wide_simd();  // the rows without lighting 16 pixels at a time
#endif
#pragma omp parallel num_threads(T)
  {
    const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
    const int y0 = int(int64_t(H) * tid / nt), y1 = int(int64_t(H) * (tid + 1) / nt);
    float* ring = o.edl ? &log_depth.at(0, tid * ring_rows) : nullptr;
    auto log_row = [&](int yy) { return ring + size_t(yy % ring_rows) * size_t(W); };
    int next = std::max(0, y0 - r);  // the next row to take logs of
    for (int y = y0; y < y1; ++y) {
      if (o.edl) {
        for (; next <= std::min(H - 1, y + r); ++next) {
          const float* z = &f.depth.at(0, next);
          float* l = log_row(next);
          for (int x = 0; x < W; ++x) l[x] = z[x] > 0 ? std::log2(z[x]) : NAN;
        }
      }
      // The ring's rows y - r .. y + r (those inside the image).
      const float* lrow[3] = {nullptr, nullptr, nullptr};  // y - r, y, y + r
      if (o.edl) {
        lrow[0] = y - r >= 0 ? log_row(y - r) : nullptr;
        lrow[1] = log_row(y);
        lrow[2] = y + r < H ? log_row(y + r) : nullptr;
      }
      // Raw pointers: the byte stores below may alias any memory, so through
      // the images the compiler would reload each buffer's address per pixel.
      const float* weight = &f.weight.at(0, y);
      const Vec3f* color = &f.color.at(0, y);
      Rgb8* shaded = &out.at(0, y);
      const Rgb8 background = o.background;
#if SSVIS_WIDE
      if (wide) {
        shade_row_wide(weight, color, bg, background, W, shaded);
        continue;
      }
#endif
      for (int x = 0; x < W; ++x) {
        const float w = weight[x];
        if (!(w > 0)) {
          shaded[x] = background;
          continue;
        }
        float k = 1.0f;
        if (o.edl) {
          const float lz = lrow[1][x];
          float sum = 0;
          for (int s = 0; s < 8; ++s) {
            const int xx = x + dx[s], yy = y + dy[s];
            if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
            // Unfilled neighbours (NaN) are far: no shadow.
            const float d = lz - lrow[kRow[s]][xx];
            sum += d > 0 ? d : 0.0f;
          }
          k = std::exp(-strength * sum / 8.0f);
        }
        const Vec3f a = color[x];
        shaded[x] = Rgb8{to8(bg[0] * (1 - w) + a.x * k * w), to8(bg[1] * (1 - w) + a.y * k * w),
                            to8(bg[2] * (1 - w) + a.z * k * w)};
      }
    }
  }
}

void shade(const FilledImage& f, const ShadeOptions& o, Image<Rgb8>& out) {
  Image<float> log_depth;
  shade(f, o, log_depth, out);
}

}  // namespace ssvis
