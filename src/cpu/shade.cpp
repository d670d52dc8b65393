// Stage 6: the final color, with optional eye-dome lighting (Boucheny 2009,
// "Interactive scientific visualization of large datasets: towards a
// perceptive-based approach", PhD thesis; as used in CloudCompare and Potree).
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <string>

#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"
#include "lanes.hpp"
#include "shade_row.hpp"
#include "steal.hpp"

namespace ssvis {

namespace {

// edl_log2: log2 z = e + log2 m with z = 2^e m, m in [sqrt 1/2, sqrt 2],
// and log2 m = t Q(t^2) with t = (m - 1) / (m + 1) (|t| <= 3 - 2 sqrt 2):
// Q's Taylor terms 2 / ((2j + 1) ln 2), j <= 4, the first left out below
// 3e-9 of the sum.
constexpr float kSqrt2 = 1.41421356f;
constexpr float kLog2Terms[5] = {2.88539008f, 0.961796694f, 0.577078016f, 0.412198583f, 0.320598898f};
// edl_shadow: exp(-strength sum / 8) = 2^y with y = sum x strength x
// kShadowRate, = 2^n 2^f with n = y rounded to an integer (f in
// [-1/2, 1/2]) and 2^f's Taylor terms (ln 2)^j / j!, j <= 7, the first left
// out below 6e-9.
constexpr float kShadowRate = -0.180336880f;  // -log2(e) / 8
constexpr float kExp2Terms[8] = {1.0f,          0.693147181f,   0.240226507f,   0.0555041087f,
                                 0.00961812911f, 0.00133335581f, 0.000154035304f, 1.52527338e-05f};
// Eye-dome lighting's sectors in the order the sum takes them: offsets
// (-r, -r), (0, -r), (r, -r), (r, 0), (r, r), (0, r), (-r, r), (-r, 0), and
// the row of the ring each reads (y - r, y, y + r).
constexpr int kEdlRow[8] = {0, 0, 0, 1, 2, 2, 2, 1};

// The albedo words, the rows without lighting, and eye-dome lighting's log
// depths and rows, at 8 lanes (at8) and 16 (at16).
#define SSVIS_KERNELS "shade_rows.inl"
#include "at_each_width.inl"

}  // namespace

// The vector kernels' log2_lanes and shadow_lanes do these operations in
// this order, lane by lane.
float edl_log2(float z) {
  z = z > FLT_MIN ? z : FLT_MIN;
  const uint32_t b = std::bit_cast<uint32_t>(z);
  float m = std::bit_cast<float>((b & 0x007fffffu) | 0x3f800000u);  // [1, 2)
  int32_t e = int32_t(b >> 23) - 127;
  const bool big = m > kSqrt2;
  m = big ? m * 0.5f : m;
  e = big ? e + 1 : e;
  const float t = (m - 1.0f) / (m + 1.0f), s = t * t;
  float q = kLog2Terms[4];
  for (int j = 3; j >= 0; --j) q = kLog2Terms[j] + s * q;
  return float(e) + t * q;
}

float edl_shadow(float sum, float strength) {
  float y = sum * (strength * kShadowRate);
  y = y > -125.0f ? y : -125.0f;  // NaN too
  y = y < 0.0f ? y : 0.0f;
  const int32_t n = int32_t(y - 0.5f);  // toward 0: f in [-1/2, 1/2]
  const float f = y - float(n);
  float p = kExp2Terms[7];
  for (int j = 6; j >= 0; --j) p = kExp2Terms[j] + f * p;
  return p * std::bit_cast<float>(uint32_t(n + 127) << 23);
}

namespace {
// An intensity as gray (the vector kernels' albedo_words do the same
// comparisons lane by lane).
float gray_of(float v, float imin, float iscale) { return std::clamp((v - imin) * iscale, 0.0f, 1.0f); }

// A point image whose keys carried colors or intensities holds no indices:
// only what it holds can be the albedo (or the gray that needs nothing).
void check_payload(const PointImage& points, AlbedoSource source) {
  const bool color = points.payload == Payload::Color, intensity = points.payload == Payload::Intensity;
  if ((color && source == AlbedoSource::Intensity) || (intensity && source == AlbedoSource::Color))
    fail_usage(std::string("pixel_albedo: the point image holds its points' ") + (color ? "colors" : "intensities") +
               ", not their indices; project with Payload::Index for another albedo source");
}
}  // namespace

void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float imin, float imax, Image<Vec3f>& out) {
  check_payload(points, source);
  const bool carried = points.payload != Payload::Index;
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
      const uint32_t c = carried ? idx : cloud.colors[idx];
      a = decode_color(c);
    } else if (source == AlbedoSource::Intensity) {
      const float g = gray_of(carried ? std::bit_cast<float>(idx) : cloud.intensity[idx], imin, iscale);
      a = Vec3f{g, g, g};
    }
    out.data[i] = a;
  }
}

void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float imin, float imax, PixelAlbedo& out) {
  check_payload(points, source);
  const int W = points.index.width, H = points.index.height;
  out.source = source;
  if (source == AlbedoSource::Gray) return;  // one gray: no words (nor their memory)
  if (points.payload == Payload::Color) {  // the words themselves
    out.word = points.index;
    return;
  }
  out.word.reshape(W, H);  // only pixels with a point are read
  const int64_t n = int64_t(W) * H;
  const float iscale = imax > imin ? 1.0f / (imax - imin) : 0.0f;
  if (points.payload == Payload::Intensity) {
    // The intensities themselves, mapped: no gather. Rows that no unit of the
    // projection reaches hold no point (PointImage::row_units), and the words
    // of pixels without one are not read: those rows are skipped (around a
    // scan, most rows).
    const uint32_t* bits = points.index.data.data();
    uint32_t* word = out.word.data.data();
#pragma omp parallel for schedule(static)
    for (int y = 0; y < H; ++y) {
      if (points.row_empty(y)) continue;
      const int64_t i0 = int64_t(y) * W;
#pragma omp simd
      for (int64_t i = i0; i < i0 + W; ++i)
        word[i] = bits[i] == kNoPoint ? 0u : std::bit_cast<uint32_t>(gray_of(std::bit_cast<float>(bits[i]), imin, iscale));
    }
    return;
  }
  const uint32_t* index = points.index.data.data();
  uint32_t* word = out.word.data.data();
#if defined(__AVX2__)
  // 16 or 8 pixels a gather instruction: at 16, twice as fast as one load a
  // pixel (the fetches are cache misses; more of them in flight).
  const void* base = source == AlbedoSource::Color ? static_cast<const void*>(cloud.colors.data())
                                                   : static_cast<const void*>(cloud.intensity.data());
#if SSVIS_WIDE
  if (wide_simd()) {
    at16::albedo_words(index, n, base, source == AlbedoSource::Color, imin, iscale, word);
    return;
  }
#endif
  at8::albedo_words(index, n, base, source == AlbedoSource::Color, imin, iscale, word);
#else
  StealSegments steal(n, 16384);
#pragma omp parallel num_threads(steal.threads())
  for (StealRange r(steal); r.next();)
    for (int64_t i = r.begin; i < r.end; ++i) {
      const uint32_t idx = index[i];
      if (idx == kNoPoint) continue;
      if (source == AlbedoSource::Color) {
        word[i] = cloud.colors[idx];
      } else {
        word[i] = std::bit_cast<uint32_t>(gray_of(cloud.intensity[idx], imin, iscale));
      }
    }
#endif
}

namespace {

uint8_t to8(float v) { return uint8_t(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); }

// A filled pixel's color: the background mixed with albedo x k by weight w.
Rgb8 mix(const float bg[3], float w, Vec3f a, float k) {
  return Rgb8{to8(bg[0] * (1 - w) + a.x * k * w), to8(bg[1] * (1 - w) + a.y * k * w),
              to8(bg[2] * (1 - w) + a.z * k * w)};
}

}  // namespace

void shade_plain_row(const float* weight, const Vec3f* color, const ShadeOptions& o, int W, Rgb8* out) {
  const Background bg(o.background);
#if SSVIS_WIDE
  if (wide_simd()) {
    at16::shade_row(weight, color, bg.c, o.background, W, out);
    return;
  }
#endif
#if defined(__AVX2__)
  at8::shade_row(weight, color, bg.c, o.background, W, out);
#else
  for (int x = 0; x < W; ++x) out[x] = weight[x] > 0 ? mix(bg.c, weight[x], color[x], 1.0f) : o.background;
#endif
}

void shade(const FilledImage& f, const ShadeOptions& o, Image<float>& log_depth, Image<Rgb8>& out) {
  const int W = f.depth.width, H = f.depth.height;
  out.reshape(W, H);
  const Background background_c(o.background);
  const float* const bg = background_c.c;
  const int r = std::max(1, o.edl_radius);
  const int dx[8] = {-r, 0, r, r, r, 0, -r, -r};
  const int dy[8] = {-r, -r, -r, 0, r, r, r, 0};
  const float strength = float(o.edl_strength);
  [[maybe_unused]] const float rate = strength * kShadowRate;  // the vector kernels' (none in a portable build)
  // Eye-dome lighting takes log2 of each depth once (NaN where unfilled),
  // not once per neighbour, into a ring of the 2r + 1 rows around the row
  // being shaded: each thread shades ranges of rows (its own segment, then
  // ranges taken from the back of another's, see steal.hpp) with a ring of
  // its own, so the log depths never take a whole image.
  const int ring_rows = 2 * r + 1;
  StealSegments steal(H, kStealRows);
  if (o.edl) log_depth.reshape(W, steal.threads() * ring_rows);  // a ring per thread that takes rows
#if SSVIS_WIDE
  const bool wide = wide_simd();  // 16 pixels at a time (else 8)
#endif
  // With lighting, the vector kernels take the pixels xa .. xb - 1, whole
  // vectors whose neighbours r to the left and right are in the row; the
  // loop below the rest (the same operations, so the same bytes).
  int xa = 0, xb = 0;
#if defined(__AVX2__)
  {
    int lanes = 8;
#if SSVIS_WIDE
    if (wide) lanes = 16;
#endif
    if (W - 2 * r >= lanes) xa = r, xb = r + (W - 2 * r) / lanes * lanes;
  }
#endif
#pragma omp parallel num_threads(steal.threads())
  {
    const int tid = omp_get_thread_num();
    float* ring = o.edl ? &log_depth.at(0, tid * ring_rows) : nullptr;
    auto log_row = [&](int yy) { return ring + size_t(yy % ring_rows) * size_t(W); };
    int next = -1;  // the next row to take logs of
    for (StealRange range(steal); range.next();) {
      const int y0 = int(range.begin), y1 = int(range.end);
      // A range that does not continue the last one (taken from the back of
      // another thread's segment) takes the logs of its rows r above again.
      if (next != std::min(H, y0 + r)) next = std::max(0, y0 - r);
      for (int y = y0; y < y1; ++y) {
        if (o.edl) {
          for (; next <= std::min(H - 1, y + r); ++next) {
            const float* z = &f.depth.at(0, next);
            float* l = log_row(next);
#if SSVIS_WIDE
            if (wide) {
              at16::log2_row(z, W, l);
              continue;
            }
#endif
#if defined(__AVX2__)
            at8::log2_row(z, W, l);
#else
            for (int x = 0; x < W; ++x) l[x] = z[x] > 0 ? edl_log2(z[x]) : NAN;
#endif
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
        if (!o.edl) {
          shade_plain_row(weight, color, o, W, shaded);
          continue;
        }
#if SSVIS_WIDE
        if (wide)
          at16::shade_row_edl(weight, color, lrow, r, rate, bg, background, xa, xb, shaded);
        else
#endif
#if defined(__AVX2__)
          at8::shade_row_edl(weight, color, lrow, r, rate, bg, background, xa, xb, shaded);
#endif
        for (int x = 0; x < W; ++x) {
          if (x == xa) x = xb;  // done above
          if (x >= W) break;
          const float w = weight[x];
          if (!(w > 0)) {
            shaded[x] = background;
            continue;
          }
          const float lz = lrow[1][x];
          float sum = 0;
          for (int s = 0; s < 8; ++s) {
            const int xx = x + dx[s], yy = y + dy[s];
            if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
            // Unfilled neighbours (NaN) are far: no shadow.
            const float d = lz - lrow[kEdlRow[s]][xx];
            sum += d > 0 ? d : 0.0f;
          }
          shaded[x] = mix(bg, w, color[x], edl_shadow(sum, strength));
        }
      }
    }
  }
}

void shade(const FilledImage& f, const ShadeOptions& o, Image<Rgb8>& out) {
  Image<float> log_depth;
  shade(f, o, log_depth, out);
}

}  // namespace ssvis
