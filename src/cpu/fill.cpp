// Stage 5: pull-push interpolation of depth and color (Gortler, Grzeszczuk,
// Szeliski, Cohen 1996, "The Lumigraph"; Marroquim, Kraus, Cavalcanti 2007,
// "Efficient point-based rendering using image reconstruction").
#include <algorithm>
#include <array>
#include <bit>

#include "ssvis/stages.hpp"

namespace ssvis {

using V4 = std::array<float, 4>;  // r, g, b, z

void fill(const PointImage& points, const OcclusionMask& mask, const Image<Vec3f>& albedo,
          const FillOptions& options, FillScratch& s, FilledImage& out) {
  const int W = points.depth.width, H = points.depth.height;
  // Levels: 0 is the image; stop at 1x1 or at options.levels.
  int levels = 1;
  for (int w = W, h = H; levels <= std::max(0, options.levels) && (w > 1 || h > 1); ++levels)
    w = (w + 1) / 2, h = (h + 1) / 2;
  s.w.resize(size_t(levels));
  s.v.resize(size_t(levels));
  // Every buffer below is written whole by its loop: reshape, no clearing.
  s.w[0].reshape(W, H);
  s.v[0].reshape(W, H);
  const int64_t n = int64_t(W) * H;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    if (mask.code.data[i] == kMaskKept) {
      const Vec3f c = albedo.data[i];
      s.w[0].data[i] = 1.0f;
      s.v[0].data[i] = V4{c.x, c.y, c.z, points.depth.data[i]};
    } else {
      s.w[0].data[i] = 0.0f;
      s.v[0].data[i] = V4{0, 0, 0, 0};
    }
  }

  // Pull: weighted mean of the 2x2 children, weight min(1, sum).
  for (int k = 1; k < levels; ++k) {
    const Image<float>& cw = s.w[size_t(k - 1)];
    const Image<V4>& cv = s.v[size_t(k - 1)];
    const int w = (cw.width + 1) / 2, h = (cw.height + 1) / 2;
    s.w[size_t(k)].reshape(w, h);
    s.v[size_t(k)].reshape(w, h);
    Image<float>& pw = s.w[size_t(k)];
    Image<V4>& pv = s.v[size_t(k)];
#pragma omp parallel for schedule(static)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        float sw = 0;
        V4 acc{0, 0, 0, 0};
        for (int dy = 0; dy < 2; ++dy) {
          const int yy = 2 * y + dy;
          if (yy >= cw.height) break;
          for (int dx = 0; dx < 2; ++dx) {
            const int xx = 2 * x + dx;
            if (xx >= cw.width) break;
            const float wc = cw.at(xx, yy);
            if (wc <= 0) continue;
            const V4& c = cv.at(xx, yy);
            for (int ch = 0; ch < 4; ++ch) acc[ch] += wc * c[ch];
            sw += wc;
          }
        }
        if (sw > 0)
          for (int ch = 0; ch < 4; ++ch) acc[ch] /= sw;
        pw.at(x, y) = std::min(1.0f, sw);
        pv.at(x, y) = acc;
      }
  }

  // Background test on an occupancy pyramid of the projected points, kept or
  // removed: a removed point still shows that a surface lies that way. Each
  // cell of each level first gathers the occupancy of its 8 neighbours into a
  // byte (bit d = sector d); a pixel then ORs one byte per level.
  s.background.reshape(W, H);
  std::fill(s.background.data.begin(), s.background.data.end(), uint8_t(0));
  if (options.background_sectors > 0) {
    constexpr int kDx[8] = {-1, 0, 1, 1, 1, 0, -1, -1};
    constexpr int kDy[8] = {-1, -1, -1, 0, 1, 1, 1, 0};
    const int top = std::min(levels - 1, options.background_levels);
    s.occupied.resize(size_t(top + 1));
    s.neighbours.resize(size_t(top + 1));
    s.occupied[0].reshape(W, H);
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) s.occupied[0].data[size_t(i)] = mask.code.data[size_t(i)] != kMaskEmpty;
    for (int k = 1; k <= top; ++k) {
      const Image<uint8_t>& c = s.occupied[size_t(k - 1)];
      Image<uint8_t>& p = s.occupied[size_t(k)];
      p.reshape((c.width + 1) / 2, (c.height + 1) / 2);
#pragma omp parallel for schedule(static)
      for (int y = 0; y < p.height; ++y)
        for (int x = 0; x < p.width; ++x) {
          const int x1 = std::min(2 * x + 1, c.width - 1), y1 = std::min(2 * y + 1, c.height - 1);
          p.at(x, y) = c.at(2 * x, 2 * y) | c.at(x1, 2 * y) | c.at(2 * x, y1) | c.at(x1, y1);
        }
    }
    for (int k = 0; k <= top; ++k) {
      const Image<uint8_t>& o = s.occupied[size_t(k)];
      Image<uint8_t>& nb = s.neighbours[size_t(k)];
      const int ow = o.width, oh = o.height;
      nb.reshape(ow, oh);
      // Cells at the edge, with bounds checks.
      auto edge_cell = [&](int x, int y) {
        uint8_t bits = 0;
        for (int d = 0; d < 8; ++d) {
          const int nx = x + kDx[d], ny = y + kDy[d];
          if (nx >= 0 && ny >= 0 && nx < ow && ny < oh && o.at(nx, ny)) bits |= uint8_t(1u << d);
        }
        nb.at(x, y) = bits;
      };
#pragma omp parallel for schedule(static)
      for (int y = 0; y < oh; ++y) {
        if (y == 0 || y == oh - 1 || ow < 3) {
          for (int x = 0; x < ow; ++x) edge_cell(x, y);
          continue;
        }
        edge_cell(0, y);
        edge_cell(ow - 1, y);
        // Inside: the 8 neighbours' 0/1 bytes shifted into place (bit d =
        // sector d: (-1,-1) (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1) (-1,0)).
        const uint8_t* up = &o.at(0, y - 1);
        const uint8_t* mid = &o.at(0, y);
        const uint8_t* dn = &o.at(0, y + 1);
        uint8_t* out = &nb.at(0, y);
#pragma omp simd
        for (int x = 1; x < ow - 1; ++x)
          out[x] = uint8_t(up[x - 1] | up[x] << 1 | up[x + 1] << 2 | mid[x + 1] << 3 | dn[x + 1] << 4 |
                           dn[x] << 5 | dn[x - 1] << 6 | mid[x - 1] << 7);
      }
    }
    const Image<uint8_t>& ot = s.occupied[size_t(top)];
#pragma omp parallel for schedule(static)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = size_t(y) * size_t(W) + size_t(x);
        if (mask.code.data[i] != kMaskEmpty) continue;
        // Sectors whose cell on the top level leaves the image are not
        // counted: a pixel near the border needs the same share of its
        // remaining sectors closed.
        const int tx = x >> top, ty = y >> top;
        unsigned inside = 0xffu;
        if (tx == 0) inside &= ~0xc1u;                  // sectors 0, 6, 7 (left)
        if (tx == ot.width - 1) inside &= ~0x1cu;       // 2, 3, 4 (right)
        if (ty == 0) inside &= ~0x07u;                  // 0, 1, 2 (up)
        if (ty == ot.height - 1) inside &= ~0x70u;      // 4, 5, 6 (down)
        unsigned closed = 0;
        for (int k = 0; k <= top; ++k) closed |= s.neighbours[size_t(k)].at(x >> k, y >> k);
        closed &= inside;
        if (8 * std::popcount(closed) < options.background_sectors * std::popcount(inside))
          s.background.data[i] = 1;
      }
  }

  // Push: blend each level with the bilinear interpolation of its parents.
  for (int k = levels - 2; k >= 0; --k) {
    const Image<float>& pw = s.w[size_t(k + 1)];
    const Image<V4>& pv = s.v[size_t(k + 1)];
    Image<float>& cw = s.w[size_t(k)];
    Image<V4>& cv = s.v[size_t(k)];
#pragma omp parallel for schedule(static)
    for (int y = 0; y < cw.height; ++y)
      for (int x = 0; x < cw.width; ++x) {
        const float w0 = cw.at(x, y);
        if (w0 >= 1.0f) continue;
        // Nearest parent and the one beside it in each axis: 9/16, 3/16,
        // 3/16, 1/16 weights; parents outside the image are dropped and the
        // rest renormalized.
        const int px = x >> 1, py = y >> 1;
        const int qx = (x & 1) ? px + 1 : px - 1, qy = (y & 1) ? py + 1 : py - 1;
        const int xs[2] = {px, qx}, ys[2] = {py, qy};
        const float bw[2] = {0.75f, 0.25f};
        float sb = 0, swb = 0;
        V4 acc{0, 0, 0, 0};
        for (int j = 0; j < 2; ++j) {
          if (ys[j] < 0 || ys[j] >= pw.height) continue;
          for (int i = 0; i < 2; ++i) {
            if (xs[i] < 0 || xs[i] >= pw.width) continue;
            const float b = bw[i] * bw[j];
            sb += b;
            const float wp = pw.at(xs[i], ys[j]);
            if (wp <= 0) continue;
            const V4& c = pv.at(xs[i], ys[j]);
            for (int ch = 0; ch < 4; ++ch) acc[ch] += b * wp * c[ch];
            swb += b * wp;
          }
        }
        if (!(swb > 0)) continue;
        const float wup = swb / sb;  // parents' weight, 0..1
        const float a = (1.0f - w0) * wup;
        const float total = w0 + a;
        V4& v = cv.at(x, y);
        for (int ch = 0; ch < 4; ++ch) v[ch] = (w0 * v[ch] + (1.0f - w0) * acc[ch] / sb) / total;
        cw.at(x, y) = total;
      }
  }

  out.depth.reshape(W, H);
  out.weight.reshape(W, H);
  out.color.reshape(W, H);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const float w = s.w[0].data[i];
    if (!(w > 0) || s.background.data[i]) {
      out.weight.data[i] = 0.0f;
      out.depth.data[i] = 0.0f;
      out.color.data[i] = Vec3f{};
      continue;
    }
    const V4& v = s.v[0].data[i];
    out.weight.data[i] = std::min(1.0f, w);
    out.depth.data[i] = v[3];
    out.color.data[i] = Vec3f{v[0], v[1], v[2]};
  }
}

}  // namespace ssvis
