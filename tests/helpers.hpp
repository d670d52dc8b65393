// Small builders shared by the tests.
#pragma once
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"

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

}  // namespace ssvis::test
