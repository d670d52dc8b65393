// Real scans from Debian and npm packages (scripts/fetch-data puts them in
// data/; `make test` runs it). Expected counts come from the files' own
// headers, read here independently of the readers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>

#include "helpers.hpp"
#include "ssvis/io.hpp"
#include "ssvis/render.hpp"

using namespace ssvis;
namespace fs = std::filesystem;

namespace {

const std::string kData = SSVIS_DATA_DIR;

bool have(const std::string& rel) { return fs::exists(kData + "/" + rel); }

#define REQUIRE_DATA(rel) \
  if (!have(rel)) GTEST_SKIP() << kData << "/" << rel << " missing: run scripts/fetch-data"

// "POINTS n" from a PCD header.
uint64_t pcd_header_points(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("POINTS ", 0) == 0) return std::stoull(line.substr(7));
  return 0;
}

void expect_finite(const PointCloud& c) {
  for (size_t i = 0; i < c.size(); ++i) {
    const Vec3f p = c.positions[i];
    ASSERT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) << "point " << i;
  }
}

}  // namespace

TEST(RealData, TableSceneLms400) {
  REQUIRE_DATA("pcl/table_scene_lms400.pcd");
  const std::string path = kData + "/pcl/table_scene_lms400.pcd";
  const PointCloud c = read_cloud(path);
  EXPECT_EQ(c.size(), pcd_header_points(path));  // 460400, no NaN points
  EXPECT_TRUE(c.has_intensity());
  EXPECT_FALSE(c.has_color());
  expect_finite(c);
  const Bounds b = c.bounds();
  for (int k = 0; k < 3; ++k) EXPECT_LT(b.max[size_t(k)] - b.min[size_t(k)], 10.0) << "a table scene, metres";
}

TEST(RealData, OrganizedStereoCloudSkipsNaNPoints) {
  REQUIRE_DATA("pcl/table_scene_mug_stereo_textured.pcd");
  const std::string path = kData + "/pcl/table_scene_mug_stereo_textured.pcd";
  const PointCloud c = read_cloud(path);
  EXPECT_EQ(pcd_header_points(path), 640u * 480u);
  EXPECT_LT(c.size(), 640u * 480u) << "the organized cloud's NaN points are skipped";
  EXPECT_GT(c.size(), 640u * 480u / 2);
  ASSERT_TRUE(c.has_color());
  expect_finite(c);
  size_t colored = 0;
  for (uint32_t k : c.colors) colored += k != 0;
  EXPECT_GT(colored, c.size() * 9 / 10);
}

TEST(RealData, RgbaCloud) {
  REQUIRE_DATA("pcl/milk.pcd");
  const std::string path = kData + "/pcl/milk.pcd";
  const PointCloud c = read_cloud(path);
  EXPECT_EQ(c.size(), pcd_header_points(path));
  EXPECT_TRUE(c.has_color());
}

TEST(RealData, LionLasTilesMerge) {
  REQUIRE_DATA("lion/r.las");
  std::vector<std::string> tiles;
  uint64_t expected = 0;
  for (const auto& e : fs::directory_iterator(kData + "/lion"))
    if (e.path().extension() == ".las") {
      tiles.push_back(e.path().string());
      std::ifstream f(e.path(), std::ios::binary);
      char h[111];
      f.read(h, sizeof h);
      uint32_t n;
      std::memcpy(&n, h + 107, 4);  // legacy point count
      expected += n;
    }
  std::sort(tiles.begin(), tiles.end());
  ASSERT_GT(tiles.size(), 100u);
  const PointCloud c = read_clouds(tiles);
  EXPECT_EQ(c.size(), expected);
  EXPECT_TRUE(c.has_color());
  EXPECT_TRUE(c.has_intensity());
  expect_finite(c);
}

TEST(RealData, RenderTheTableSceneWithEveryMethod) {
  REQUIRE_DATA("pcl/table_scene_lms400.pcd");
  const PointCloud c = read_cloud(kData + "/pcl/table_scene_lms400.pcd");
  const Camera cam = frame_cloud(c, 320, 240);
  Renderer r(c);
  for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
    RenderOptions o;
    o.method = m;
    const Frame& f = r.render(cam, o);
    const RenderStats& s = r.stats();
    EXPECT_EQ(s.project.culled, 0u) << "the default camera frames the whole cloud";
    EXPECT_GT(s.project.pixels, 5000u);
    if (m == Method::None) EXPECT_EQ(s.removed, 0u);
    else EXPECT_GT(s.removed, 0u) << method_name(m);
    EXPECT_GT(double(s.kept), 0.5 * double(s.project.pixels)) << method_name(m);
    size_t lit = 0;
    for (const Rgb8& p : f.color.data) lit += p.r > 0;
    EXPECT_GT(lit, s.project.pixels) << "the fill closes gaps between the points";
  }
}

#ifdef SSVIS_HAVE_GL
// The GL backend on real scans: LiDAR with intensity (and eye-dome lighting)
// and the statue's merged LAS tiles with colors; same masks and depths as
// the CPU, colors equal (within 1 of 255 with eye-dome lighting).
TEST(RealData, GlBackendMatchesTheCpuOnRealScans) {
  REQUIRE_DATA("pcl/table_scene_lms400.pcd");
  REQUIRE_DATA("lion/r.las");
  std::vector<std::string> tiles;
  for (const auto& e : fs::directory_iterator(kData + "/lion"))
    if (e.path().extension() == ".las") tiles.push_back(e.path().string());
  std::sort(tiles.begin(), tiles.end());
  const PointCloud clouds[] = {read_cloud(kData + "/pcl/table_scene_lms400.pcd"), read_clouds(tiles)};
  for (const PointCloud& c : clouds) {
    const Camera cam = frame_cloud(c, 320, 240);
    Renderer cpu(c);
    std::unique_ptr<FrameRenderer> gl = make_renderer(c, Backend::Gl);
    for (ShadeMode shade : {ShadeMode::Auto, ShadeMode::Edl}) {
      RenderOptions o;
      o.shade = shade;
      const Frame& fc = cpu.render(cam, o);
      const Frame& fg = gl->render(cam, o);
      EXPECT_EQ(fc.mask.data, fg.mask.data);
      EXPECT_EQ(fc.point_depth.data, fg.point_depth.data);
      EXPECT_EQ(fc.depth.data, fg.depth.data);
      int worst = 0;
      for (size_t i = 0; i < fc.color.size(); ++i)
        worst = std::max({worst, std::abs(fc.color.data[i].r - fg.color.data[i].r),
                          std::abs(fc.color.data[i].g - fg.color.data[i].g),
                          std::abs(fc.color.data[i].b - fg.color.data[i].b)});
      EXPECT_LE(worst, shade == ShadeMode::Edl || !c.has_color() ? 1 : 0) << c.size() << " points";
    }
  }
}
#endif
