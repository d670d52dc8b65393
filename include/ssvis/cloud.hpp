// The point cloud as ssvis holds it in memory.
//
// Positions are float, relative to a double `offset`, so georeferenced
// coordinates (x = 589500.0) keep millimetre precision: world = offset + p.
// Units are the file's scene units (metres for LiDAR data).
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace ssvis {

struct Vec3f {
  float x = 0, y = 0, z = 0;
};

struct Bounds {
  std::array<double, 3> min{0, 0, 0};  // world coordinates
  std::array<double, 3> max{0, 0, 0};
};

// Packs 8-bit r, g, b into one word: r | g << 8 | b << 16.
constexpr uint32_t pack_rgb(uint32_t r, uint32_t g, uint32_t b) { return r | (g << 8) | (b << 16); }
constexpr uint8_t red(uint32_t c) { return uint8_t(c); }
constexpr uint8_t green(uint32_t c) { return uint8_t(c >> 8); }
constexpr uint8_t blue(uint32_t c) { return uint8_t(c >> 16); }

struct PointCloud {
  std::array<double, 3> offset{0, 0, 0};  // world = offset + position
  std::vector<Vec3f> positions;            // one per point
  std::vector<uint32_t> colors;            // empty, or one pack_rgb() per point
  std::vector<float> intensity;            // empty, or one per point (file units)

  size_t size() const { return positions.size(); }
  bool has_color() const { return !colors.empty(); }
  bool has_intensity() const { return !intensity.empty(); }

  // Bounds of the points in world coordinates; all zero for an empty cloud.
  Bounds bounds() const;
};

// Reorders the points (with their colors and intensity) along a Morton
// (Z-order) curve over their bounds, so points near in space are near in
// memory: the projection's writes then hit the cache. Returns, for each new
// position, the point's old index, to reorder other per-point arrays with.
// Rendering a reordered cloud gives the same image except where two points
// have exactly the same depth on one pixel (the lower index wins, where the
// keys carry indices: see Payload). The curve spans the finite coordinates'
// bounds; a coordinate that is not finite goes to its axis's last cell
// (-inf to the first). The order is the same for any thread count. Throws
// Error(Internal) when the colors or intensities are not one a point.
std::vector<uint32_t> sort_morton(PointCloud& cloud);

}  // namespace ssvis
