// The GL backend against the CPU backend, stage by stage, on Mesa's llvmpipe
// in CI (scripts/setup installs it): integer results (projection winners,
// pyramid sources, levels, density cells, masks) must be equal; floats
// equal to FloatTol (llvmpipe is IEEE and the shaders keep the CPU's
// operation order, so the expected error is 0); shaded colors equal
// without eye-dome lighting and within 1 of 255 with it (the driver's exp
// and log2 are approximations).
#include <gtest/gtest.h>

#include <bit>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include <EGL/egl.h>

#include "gl/gl.hpp"
#include "helpers.hpp"
#include "ssvis/error.hpp"
#include "ssvis/gl.hpp"
#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

namespace ssvis {
namespace {

constexpr double kFloatTol = 1e-5;  // relative, on depths, weights and colors

// Every pass checks for OpenGL errors and names itself (before any test).
const bool kDebugPasses = (setenv("SSVIS_GL_DEBUG", "1", 0), true);

// First mismatch of two integer images, or "" when equal.
template <class A, class B>
std::string diff_exact(const Image<A>& cpu, const Image<B>& gl, const char* what) {
  if (cpu.width != gl.width || cpu.height != gl.height)
    return std::string(what) + ": size " + std::to_string(cpu.width) + "x" +
           std::to_string(cpu.height) + " (cpu) vs " + std::to_string(gl.width) + "x" +
           std::to_string(gl.height) + " (gl)";
  size_t count = 0, first = 0;
  for (size_t i = 0; i < cpu.data.size(); ++i)
    if (!(cpu.data[i] == gl.data[i])) {
      if (count++ == 0) first = i;
    }
  if (count == 0) return "";
  std::ostringstream s;
  s << what << ": " << count << " of " << cpu.data.size() << " differ; first at (" << first % size_t(cpu.width)
    << ", " << first / size_t(cpu.width) << "): cpu " << +cpu.data[first] << ", gl " << +gl.data[first];
  return s.str();
}

// Largest relative error of two float images (NaN and inf must match),
// with the pixel where it is, or "" when within `tol`.
std::string diff_float(const Image<float>& cpu, const Image<float>& gl, const char* what,
                       double tol = kFloatTol) {
  if (cpu.width != gl.width || cpu.height != gl.height) return std::string(what) + ": sizes differ";
  double worst = 0;
  size_t at = 0;
  for (size_t i = 0; i < cpu.data.size(); ++i) {
    const float a = cpu.data[i], b = gl.data[i];
    double e = 0;
    if (std::isnan(a) || std::isnan(b) || std::isinf(a) || std::isinf(b))
      e = (std::isnan(a) && std::isnan(b)) || a == b ? 0 : INFINITY;
    else
      e = std::abs(double(a) - double(b)) / std::max(1.0, std::abs(double(a)));
    if (e > worst) worst = e, at = i;
  }
  if (worst <= tol) return "";
  std::ostringstream s;
  s.precision(9);
  s << what << ": largest error " << worst << " at (" << at % size_t(cpu.width) << ", "
    << at / size_t(cpu.width) << "): cpu " << cpu.data[at] << ", gl " << gl.data[at];
  return s.str();
}

Image<float> channel(const Image<Vec3f>& img, int c) {
  Image<float> out(img.width, img.height);
  for (size_t i = 0; i < img.data.size(); ++i)
    out.data[i] = c == 0 ? img.data[i].x : c == 1 ? img.data[i].y : img.data[i].z;
  return out;
}

// Largest per-channel difference of two color images, with where.
int color_error(const Image<Rgb8>& a, const Image<Rgb8>& b, std::string* where) {
  int worst = 0;
  for (size_t i = 0; i < a.data.size(); ++i) {
    const int d = std::max({std::abs(a.data[i].r - b.data[i].r), std::abs(a.data[i].g - b.data[i].g),
                            std::abs(a.data[i].b - b.data[i].b)});
    if (d > worst) {
      worst = d;
      std::ostringstream s;
      s << "(" << i % size_t(a.width) << ", " << i / size_t(a.width) << ")";
      *where = s.str();
    }
  }
  return worst;
}

// Renders one view on both backends and compares every stage's output.
void expect_same(const PointCloud& cloud, GlRenderer& gl, const Camera& cam, const RenderOptions& o,
                 int color_tol = 0) {
  SCOPED_TRACE(std::string("method ") + method_name(o.method));
  {
    // With the keys carrying the winners' colors (the default where the
    // albedo is the colors): the same frames and the same colors at the
    // pixels on both backends, neither keeping the winners.
    Renderer carried(cloud);
    RenderOptions oc = o;
    oc.winners = false;
    const Frame& f = carried.render(cam, oc);
    const Frame g = gl.render(cam, oc);
    PointImage pc, pg;
    gl.read_points(pg);
    EXPECT_EQ(carried.points().payload, pg.payload);
    EXPECT_EQ(diff_exact(carried.points().index, pg.index, "winner index or color"), "");
    EXPECT_EQ(diff_exact(f.mask, g.mask, "frame mask, carried"), "");
    EXPECT_EQ(diff_float(f.depth, g.depth, "frame depth, carried"), "");
    std::string where;
    EXPECT_LE(color_error(f.color, g.color, &where), color_tol) << "carried: largest color error at " << where;
    Image<uint32_t> w;
    if (carried.points().payload == Payload::Color) {
      EXPECT_THROW(carried.read_winners(w), Error);
      EXPECT_THROW(gl.read_winners(w), Error);
    }
  }
  // Stage by stage with the winners kept (their indices in the keys).
  Renderer cpu(cloud);
  RenderOptions ow = o;
  ow.winners = true;
  const Frame& fc = cpu.render(cam, ow);
  const Frame fg = gl.render(cam, ow);  // a copy: read_* below do not touch it

  PointImage pg;
  gl.read_points(pg);
  EXPECT_EQ(diff_exact(cpu.points().index, pg.index, "winner index"), "");
  EXPECT_EQ(diff_float(fc.point_depth, pg.depth, "point depth", 0), "");  // moved into the frame
  const RenderStats &sc = cpu.stats(), &sg = gl.stats();
  EXPECT_EQ(sc.project.culled, sg.project.culled);
  EXPECT_EQ(sc.project.projected, sg.project.projected);
  EXPECT_EQ(sc.project.pixels, sg.project.pixels);
  EXPECT_EQ(sc.removed, sg.removed);
  EXPECT_EQ(sc.kept, sg.kept);

  if (o.method != Method::None) {
    DepthPyramid yg;
    gl.read_pyramid(yg);
    ASSERT_EQ(cpu.pyramid().levels(), yg.levels());
    for (int k = 0; k < yg.levels(); ++k) {
      SCOPED_TRACE("pyramid level " + std::to_string(k));
      EXPECT_EQ(diff_float(cpu.pyramid().z[size_t(k)], yg.z[size_t(k)], "pyramid z", 0), "");
      if (k > 0) {  // level 0 stores no sources
        EXPECT_EQ(diff_exact(cpu.pyramid().src[size_t(k)], yg.src[size_t(k)], "pyramid source"), "");
      }
    }
    LevelMap lg;
    gl.read_levels(lg);
    EXPECT_EQ(diff_exact(per_pixel_levels(cpu.levels(), cpu.pyramid()), lg.level, "level"), "");
    if (o.method == Method::Density) {
      DensityGrid gg;
      gl.read_density_grid(gg);
      const DensityGrid& gc = cpu.density_grid();
      EXPECT_EQ(diff_float(gc.zmin, gg.zmin, "cell zmin", 0), "");
      EXPECT_EQ(diff_exact(gc.front_count, gg.front_count, "cell front count"), "");
      EXPECT_EQ(diff_float(gc.sigma, gg.sigma, "cell sigma", 0), "");
      EXPECT_EQ(diff_exact(gc.raw_level, gg.raw_level, "cell raw level"), "");
      EXPECT_EQ(diff_exact(gc.cell_level, gg.cell_level, "cell level"), "");
    }
  }
  OcclusionMask mg;
  gl.read_mask(mg);
  EXPECT_EQ(diff_exact(fc.mask, mg.code, "mask"), "");  // the CPU's, moved into the frame
  EXPECT_EQ(diff_exact(fc.mask, fg.mask, "frame mask"), "");

  FilledImage flg;
  gl.read_filled(flg);
  // The CPU's filled weight and color (without eye-dome lighting, its rows
  // are shaded as they are filled and not kept): fill() on its inputs.
  PointImage pc;
  pc.depth = fc.point_depth;
  pc.index = cpu.points().index;
  OcclusionMask mc;
  mc.code = fc.mask;
  FillScratch scratch;
  FilledImage flc;
  fill(pc, mc, cpu.albedo(), ow.fill, scratch, flc);
  EXPECT_EQ(diff_float(flc.depth, fc.depth, "fill depth, again", 0), "");
  if (!cpu.filled().weight.data.empty()) {
    EXPECT_EQ(diff_float(flc.weight, cpu.filled().weight, "fill weight, again", 0), "");
  }
  EXPECT_EQ(diff_float(flc.weight, flg.weight, "fill weight"), "");
  EXPECT_EQ(diff_float(fc.depth, flg.depth, "fill depth"), "");  // the CPU's, moved into the frame
  for (int c = 0; c < 3; ++c)
    EXPECT_EQ(diff_float(channel(flc.color, c), channel(flg.color, c), "fill color"), "") << "channel " << c;
  EXPECT_EQ(diff_float(fc.depth, fg.depth, "frame depth"), "");
  EXPECT_EQ(diff_float(fc.point_depth, fg.point_depth, "frame point depth", 0), "");
  std::string where;
  EXPECT_LE(color_error(fc.color, fg.color, &where), color_tol) << "largest color error at " << where;
}

// The GL renderer, or a failed test naming why there is none: CI installs
// Mesa, so a missing context is a defect, not a reason to skip.
std::unique_ptr<GlRenderer> make_gl(const PointCloud& cloud, const GlOptions& o = {}) {
  try {
    return std::make_unique<GlRenderer>(cloud, o);
  } catch (const Error& e) {
    ADD_FAILURE() << "no GL renderer: " << e.what();
    return nullptr;
  }
}

const PointCloud& room_cloud() {
  static const PointCloud cloud = [] {
    ScanOptions s;
    s.points = 200'000;
    return scan_scene(make_indoor_scene(), s);
  }();
  return cloud;
}

TEST(Gl, ContextIsOpenGL45) {
  PointCloud cloud;
  test::add_plane(cloud, test::axis_camera(8, 8, 8), 1.0, 1);
  auto gl = make_gl(cloud);
  ASSERT_TRUE(gl);
  EXPECT_NE(gl->describe().find("OpenGL 4."), std::string::npos) << gl->describe();
  EXPECT_EQ(gl->backend(), Backend::Gl);
}

// Hand-checkable: a 4x4 front square at z = 1 over a full back plane at
// z = 3, on a 16x16 axis camera; two points tie on one pixel.
TEST(Gl, TwoPlanesHaveTheKnownWinners) {
  const Camera cam = test::axis_camera(16, 16, 16);
  PointCloud cloud;
  test::add_plane(cloud, cam, 3.0, 1, 0, 0, -1, -1, pack_rgb(0, 0, 255));
  const size_t front0 = cloud.size();
  test::add_plane(cloud, cam, 1.0, 1, 6, 6, 10, 10, pack_rgb(255, 0, 0));
  const size_t tie = cloud.size();
  // At the same depth as pixel (6, 6)'s red point, with a lower color word
  // (1 against 255) and a higher index: the two rules differ there.
  test::add_plane(cloud, cam, 1.0, 1, 6, 6, 7, 7, pack_rgb(1, 0, 0));
  auto gl = make_gl(cloud);
  ASSERT_TRUE(gl);
  RenderOptions o;
  o.method = Method::None;
  for (bool winners : {true, false}) {
    SCOPED_TRACE(winners ? "winners kept" : "colors carried");
    o.winners = winners;
    const Frame& f = gl->render(cam, o);
    PointImage p;
    gl->read_points(p);
    EXPECT_EQ(p.payload, winners ? Payload::Index : Payload::Color);
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x) {
        const bool front = x >= 6 && x < 10 && y >= 6 && y < 10;
        uint32_t want = front ? uint32_t(front0 + size_t(y - 6) * 4 + size_t(x - 6)) : uint32_t(y * 16 + x);
        if (!winners) want = x == 6 && y == 6 ? pack_rgb(1, 0, 0) : cloud.colors[want];
        ASSERT_EQ(p.index.at(x, y), want) << "pixel " << x << ", " << y;
        ASSERT_EQ(p.depth.at(x, y), front ? 1.0f : 3.0f);
      }
    if (winners) {
      EXPECT_NE(p.index.at(6, 6), uint32_t(tie));  // the tie goes to the lower index
    }
    EXPECT_EQ(f.color.at(6, 6), winners ? (Rgb8{255, 0, 0}) : (Rgb8{1, 0, 0}));  // or to the lower color
    EXPECT_EQ(f.color.at(7, 6), (Rgb8{255, 0, 0}));
    EXPECT_EQ(f.color.at(0, 0), (Rgb8{0, 0, 255}));
    // The CPU backend alike.
    Renderer cpu(cloud);
    const Frame& fc = cpu.render(cam, o);
    EXPECT_EQ(fc.color.data, f.color.data);
    EXPECT_EQ(cpu.points().index.data, p.index.data);
  }
  o.winners = false;
  EXPECT_EQ(gl->stats().project.pixels, 256u);
  EXPECT_EQ(gl->stats().project.culled, 0u);
  // The back plane behind the square is what occlusion removes; the CPU agrees.
  for (Method m : {Method::Fixed, Method::Depth, Method::Density}) {
    o.method = m;
    expect_same(cloud, *gl, cam, o);
  }
}

TEST(Gl, CullsLikeTheCpu) {
  const Camera cam = test::axis_camera(32, 24, 20);
  PointCloud cloud;
  test::add_plane(cloud, cam, 2.0, 1);
  cloud.positions.push_back({0, 0, -1});                 // behind
  cloud.positions.push_back({0, 0, 1e-4f});              // before the near plane
  cloud.positions.push_back({100, 0, 1});                // outside
  cloud.positions.push_back({NAN, 0, 1});                // not finite
  cloud.positions.push_back({0, INFINITY, 1});
  cloud.colors.resize(cloud.positions.size(), 0xffffff);
  auto gl = make_gl(cloud);
  ASSERT_TRUE(gl);
  RenderOptions o;
  expect_same(cloud, *gl, cam, o);
  EXPECT_EQ(gl->stats().project.culled, 5u);
}

class GlRoom : public ::testing::TestWithParam<Method> {};

TEST_P(GlRoom, EveryStageMatchesTheCpuInBothDemoViews) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  RenderOptions o;
  o.method = GetParam();
  for (char v : {'A', 'B'}) {
    SCOPED_TRACE(std::string("view ") + v);
    expect_same(room_cloud(), *gl, demo_view(v, 200, 150), o);
  }
}

INSTANTIATE_TEST_SUITE_P(AllRules, GlRoom,
                         ::testing::Values(Method::None, Method::Fixed, Method::Depth, Method::Density),
                         [](const auto& info) { return std::string(method_name(info.param)); });

// The GL occlusion test's sums are the rule's to the last bit, not only on
// the same side of the default threshold as the CPU's: checked at
// thresholds of exactly some pixels' sums (see expect_sums_exactly), on the
// GL backend's own pyramid, at levels 0 to 2.
TEST(Gl, OcclusionSumsAreTheRulesToTheLastBit) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  const Camera cam = demo_view('A', 160, 120);
  RenderOptions o;
  o.method = Method::Fixed;
  o.param = 2;
  gl->render(cam, o);
  DepthPyramid pyr;
  gl->read_pyramid(pyr);
  LevelMap lm;
  gl->read_levels(lm);
  std::vector<test::PixelSum> sums;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x)
      if (pyr.z[0].at(x, y) < INFINITY) sums.push_back({x, y, test::plain_occlusion_sum(pyr, lm, x, y)});
  ASSERT_GT(sums.size(), size_t(cam.width) * size_t(cam.height) / 2);
  test::expect_sums_exactly(sums, 48, [&](double threshold) {
    o.threshold = threshold;
    return gl->render(cam, o).mask;
  });
}

TEST(Gl, OptionsMatchTheCpu) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  const Camera cam = demo_view('A', 160, 120);
  RenderOptions o;
  o.e_cells = 0;  // the paper's fixed e
  o.e = 0.08;
  o.median = false;
  o.density_cell = 8;
  o.threshold = 0.35;
  o.max_level = 5;
  expect_same(room_cloud(), *gl, cam, o);
  o = RenderOptions{};
  o.fill.levels = 3;
  o.fill.background_sectors = 0;
  o.method = Method::Depth;
  o.param = 40;
  expect_same(room_cloud(), *gl, cam, o);
  o = RenderOptions{};
  o.fill.background_levels = 2;
  o.fill.background_sectors = 5;
  o.shading.background = Rgb8{20, 40, 200};
  expect_same(room_cloud(), *gl, cam, o);
  o = RenderOptions{};
  o.method = Method::Fixed;
  o.param = 0;
  expect_same(room_cloud(), *gl, cam, o);
}

TEST(Gl, ShadingSourcesAndEyeDomeLighting) {
  PointCloud cloud = room_cloud();
  cloud.intensity.resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) cloud.intensity[i] = float((i * 7919) % 1000);
  auto gl = make_gl(cloud);
  ASSERT_TRUE(gl);
  const Camera cam = demo_view('B', 120, 90);
  RenderOptions o;
  o.shade = ShadeMode::Intensity;
  expect_same(cloud, *gl, cam, o);
  o.shade = ShadeMode::Edl;
  o.shading.edl_radius = 2;
  expect_same(cloud, *gl, cam, o, 1);
  PointCloud bare;
  bare.positions = room_cloud().positions;  // no color, no intensity: gray with EDL
  auto gl2 = make_gl(bare);
  ASSERT_TRUE(gl2);
  expect_same(bare, *gl2, cam, RenderOptions{}, 1);
}

// Without RenderOptions::fill.depth the GL frame has no filled depth, as
// the CPU's (it is not read back), and the same colors and mask; with
// eye-dome lighting it has them anyway.
TEST(Gl, LeavesOutTheFilledDepthLikeTheCpu) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  const Camera cam = demo_view('A', 96, 72);
  for (ShadeMode shade : {ShadeMode::Auto, ShadeMode::Edl}) {
    SCOPED_TRACE(shade == ShadeMode::Edl ? "lighting" : "colors");
    RenderOptions o;
    o.shade = shade;
    const Frame with = gl->render(cam, o);
    ASSERT_EQ(with.depth.size(), size_t(96 * 72));
    o.fill.depth = false;
    const Frame without = gl->render(cam, o);
    EXPECT_EQ(without.color.data, with.color.data);
    EXPECT_EQ(without.mask.data, with.mask.data);
    EXPECT_EQ(gl->stats().filled_depth, shade == ShadeMode::Edl);
    if (shade == ShadeMode::Edl)
      EXPECT_EQ(diff_float(without.depth, with.depth, "filled depth"), "");
    else
      EXPECT_TRUE(without.depth.data.empty());
    Renderer cpu(room_cloud());
    const Frame& fc = cpu.render(cam, o);
    EXPECT_EQ(fc.depth.size(), without.depth.size());
    EXPECT_EQ(cpu.stats().filled_depth, gl->stats().filled_depth);
  }
}

TEST(Gl, SmallChunksGiveTheSameFrame) {
  // 200k points in chunks of 8192: many uploads, dispatches and albedo passes.
  GlOptions go;
  go.chunk_points = 8192;
  auto gl = make_gl(room_cloud(), go);
  ASSERT_TRUE(gl);
  expect_same(room_cloud(), *gl, demo_view('A', 128, 96), RenderOptions{});
}

TEST(Gl, ReusesBuffersAcrossSizes) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  RenderOptions o;
  expect_same(room_cloud(), *gl, demo_view('A', 96, 64), o);
  expect_same(room_cloud(), *gl, demo_view('B', 31, 17), o);  // odd sizes, smaller
  expect_same(room_cloud(), *gl, demo_view('A', 96, 64), o);
}

TEST(Gl, RejectsBadOptionsLikeTheCpu) {
  auto gl = make_gl(room_cloud());
  ASSERT_TRUE(gl);
  RenderOptions o;
  o.threshold = 3;
  EXPECT_THROW(gl->render(demo_view('A', 32, 32), o), Error);
  o = RenderOptions{};
  o.shade = ShadeMode::Intensity;  // the room has no intensity
  EXPECT_THROW(gl->render(demo_view('A', 32, 32), o), Error);
  Camera bad = demo_view('A', 32, 32);
  bad.width = 0;
  EXPECT_THROW(gl->render(bad, RenderOptions{}), Error);
}

// A viewer renders in its window's context: the renderer then uses the
// current one, and the color buffer holds the frame for drawing.
TEST(Gl, RendersInTheCallersContext) {
  gl::Context window;  // stands in for a GLFW window's context
  window.make_current();
  GlOptions go;
  go.own_context = false;
  std::unique_ptr<GlRenderer> gl;
  ASSERT_NO_THROW(gl = std::make_unique<GlRenderer>(room_cloud(), go));
  EXPECT_NE(gl->describe().find("the caller's context"), std::string::npos);
  const Camera cam = demo_view('A', 80, 60);
  expect_same(room_cloud(), *gl, cam, RenderOptions{});
  const Frame& f = gl->render(cam, RenderOptions{});
  std::vector<uint32_t> words(f.color.size());
  glGetNamedBufferSubData(gl->color_buffer(), 0, GLsizeiptr(words.size() * 4), words.data());
  for (size_t i = 0; i < words.size(); ++i)
    ASSERT_EQ((Rgb8{red(words[i]), green(words[i]), blue(words[i])}), f.color.data[i]) << i;
  gl.reset();
  // With no context current, it refuses clearly.
  eglMakeCurrent(eglGetCurrentDisplay(), EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  try {
    GlRenderer none(room_cloud(), go);
    ADD_FAILURE() << "made a renderer without a context";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Device);
    EXPECT_NE(std::string(e.what()).find("no OpenGL context is current"), std::string::npos) << e.what();
  }
}

TEST(Gl, EmptyCloudRendersBackground) {
  PointCloud cloud;
  auto gl = make_gl(cloud);
  ASSERT_TRUE(gl);
  RenderOptions o;
  o.shading.background = Rgb8{1, 2, 3};
  const Frame& f = gl->render(test::axis_camera(8, 8, 8), o);
  for (const Rgb8& c : f.color.data) ASSERT_EQ(c, (Rgb8{1, 2, 3}));
  EXPECT_EQ(gl->stats().project.pixels, 0u);
}

}  // namespace
}  // namespace ssvis
