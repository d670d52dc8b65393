// Small builders shared by the tests.
#pragma once
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/stages.hpp"

namespace ssvis::test {

// Camera at the origin looking along +z (x right, y down), identity extrinsic.
inline Camera axis_camera(int w, int h, double f) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fx = c.fy = f;
  c.cx = w / 2.0;
  c.cy = h / 2.0;
  return c;
}

// Points on the plane z = depth, one at the centre of every `step`-th pixel
// of `cam` (an axis camera), so each lands on a known pixel.
inline void add_plane(PointCloud& cloud, const Camera& cam, double depth, int step, int x0 = 0,
                      int y0 = 0, int x1 = -1, int y1 = -1, uint32_t color = 0x808080) {
  if (x1 < 0) x1 = cam.width;
  if (y1 < 0) y1 = cam.height;
  for (int y = y0; y < y1; y += step)
    for (int x = x0; x < x1; x += step) {
      const double u = x + 0.5, v = y + 0.5;
      cloud.positions.push_back(Vec3f{float((u - cam.cx) / cam.fx * depth),
                                      float((v - cam.cy) / cam.fy * depth), float(depth)});
      cloud.colors.push_back(color);
    }
}

// n points uniform in the cube [lo, hi)^3 (seeded), in Morton order when
// `sorted`.
inline PointCloud random_cube(size_t n, float lo, float hi, unsigned seed, bool sorted) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  PointCloud c;
  for (size_t i = 0; i < n; ++i) {
    const float x = u(rng), y = u(rng), z = u(rng);
    c.positions.push_back({x, y, z});
  }
  if (sorted) sort_morton(c);
  return c;
}

// A fresh empty folder under the system temp dir, private to this process
// (ctest runs tests in parallel processes).
inline std::string temp_dir(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() /
           ("ssvis_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

inline void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}

inline std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// The occlusion test's sum of sector openness at pixel (x, y) (not
// background), by the rule of stages.hpp written out plainly, cell by cell
// with bounds checks.
inline float plain_occlusion_sum(const DepthPyramid& pyr, const LevelMap& lm, int x, int y) {
  const int dx8[8] = {-1, 0, 1, 1, 1, 0, -1, -1}, dy8[8] = {-1, -1, -1, 0, 1, 1, 1, 0};
  const Vec3f p = pyr.position(0, x, y);
  const float il = 1.0f / std::sqrt(p.x * p.x + p.y * p.y + p.z * p.z);
  const float ex = -p.x * il, ey = -p.y * il, ez = -p.z * il;
  float sector[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  for (int k = 0; k <= std::min(int(lm.level.at(x, y)), pyr.levels() - 1); ++k)
    for (int s = 0; s < 8; ++s) {
      const int nx = (x >> k) + dx8[s], ny = (y >> k) + dy8[s];
      const Image<float>& zk = pyr.z[size_t(k)];
      if (nx < 0 || ny < 0 || nx >= zk.width || ny >= zk.height || !(zk.at(nx, ny) < INFINITY)) continue;
      const Vec3f q = pyr.position(k, nx, ny);
      const float dx = q.x - p.x, dy = q.y - p.y, dz = q.z - p.z;
      const float d2 = dx * dx + dy * dy + dz * dz;
      if (!(d2 > 0)) continue;
      sector[s] = std::min(sector[s], 1.0f - (dx * ex + dy * ey + dz * ez) / std::sqrt(d2));
    }
  float sum = 0;
  for (float v : sector) sum += v;
  return sum;
}

// A pixel's sum of sector openness, as the occlusion test's rule gives it.
struct PixelSum {
  int x, y;
  float sum;
};

// Checks that an occlusion test has exactly these sums: for `count` of them
// (spread over the list), a mask at threshold sum / 8 keeps the pixel and
// one at the next float above removes it. `mask_at(threshold)` runs the
// test and returns its mask codes.
template <class MaskAt>
void expect_sums_exactly(const std::vector<PixelSum>& sums, size_t count, MaskAt mask_at) {
  ASSERT_FALSE(sums.empty());
  const size_t step = std::max<size_t>(1, sums.size() / count);
  for (size_t i = step / 2; i < sums.size(); i += step) {
    const PixelSum& p = sums[i];
    // threshold x 8, as the test takes it, is then the sum exactly.
    const Image<uint8_t> at = mask_at(double(p.sum) / 8.0);
    EXPECT_EQ(at.at(p.x, p.y), kMaskKept) << "pixel " << p.x << ", " << p.y << ": sum " << p.sum;
    const Image<uint8_t> above = mask_at(double(std::nextafter(p.sum, INFINITY)) / 8.0);
    EXPECT_EQ(above.at(p.x, p.y), kMaskRemoved) << "pixel " << p.x << ", " << p.y << ": sum " << p.sum;
  }
}

}  // namespace ssvis::test
