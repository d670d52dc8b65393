// Stage 6: the final color, with optional eye-dome lighting (Boucheny 2009,
// "Interactive scientific visualization of large datasets: towards a
// perceptive-based approach", PhD thesis; as used in CloudCompare and Potree).
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

#include "ssvis/stages.hpp"
#include "lanes.hpp"

namespace ssvis {

namespace {

// The albedo words and the rows without lighting at 8 lanes (at8) and 16
// (at16).
#define SSVIS_KERNELS "shade_rows.inl"
#include "at_each_width.inl"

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
#endif
}

namespace {

uint8_t to8(float v) { return uint8_t(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); }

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
  const bool wide = wide_simd();  // the rows without lighting 16 pixels at a time (else 8)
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
      if (!o.edl && wide) {
        at16::shade_row(weight, color, bg, background, W, shaded);
        continue;
      }
#endif
#if defined(__AVX2__)
      if (!o.edl) {
        at8::shade_row(weight, color, bg, background, W, shaded);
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
