// The evaluation: its metrics by hand, and a small run of the whole
// experiment checking what must hold for it to be honest.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <omp.h>

#include "helpers.hpp"
#include "ssvis/eval.hpp"

using namespace ssvis;

TEST(EvalMetrics, DepthPsnrByHand) {
  Image<float> a(4, 2, 2.0f), b(4, 2, 2.0f);
  EXPECT_TRUE(std::isinf(depth_psnr(a, b, 10)));
  for (float& v : a.data) v += 1.0f;  // off by far / 10 everywhere: MSE 0.01, 20 dB
  EXPECT_NEAR(depth_psnr(a, b, 10), 20.0, 1e-9);
  a = b;
  a.at(0, 0) += 10.0f;  // one pixel of 8 off by far: MSE 1/8
  EXPECT_NEAR(depth_psnr(a, b, 10), 10 * std::log10(8.0), 1e-9);
}

TEST(EvalMetrics, ClassifyByHand) {
  Image<uint8_t> mask(5, 1, kMaskEmpty);
  mask.data = {kMaskRemoved, kMaskRemoved, kMaskKept, kMaskKept, kMaskEmpty};
  const std::vector<uint8_t> occ = {1, 0, 1, 0, 1};
  const Classification c = classify(mask, occ);
  EXPECT_EQ(c.pixels, 4u);
  EXPECT_EQ(c.occluded, 2u);  // the empty pixel does not count
  EXPECT_EQ(c.tp, 1u);
  EXPECT_EQ(c.fp, 1u);
  EXPECT_EQ(c.fn, 1u);
  EXPECT_DOUBLE_EQ(c.precision(), 0.5);
  EXPECT_DOUBLE_EQ(c.recall(), 0.5);
  EXPECT_DOUBLE_EQ(c.f1(), 0.5);
  EXPECT_DOUBLE_EQ(c.see_through(), 0.5);
}

TEST(EvalMetrics, MeshDepthOfAWall) {
  // A wall 5 m in front of the camera: view-space depth 5 at every pixel
  // (a plane facing the camera has constant z, not constant distance).
  Scene s;
  s.boxes.push_back({{-100, -100, 5}, {100, 100, 6}, 0, "wall"});
  Camera cam = ssvis::test::axis_camera(16, 12, 10);
  const Image<float> d = mesh_depth(s, cam);
  EXPECT_NEAR(d.at(0, 0), 5.0f, 1e-5);
  EXPECT_NEAR(d.at(8, 6), 5.0f, 1e-5);
  PointCloud c;
  c.positions = {{1, 1, 7}, {0, 0, 5}};
  const auto zp = mesh_depth_at_points(s, c, cam);
  EXPECT_NEAR(zp[0], 5.0f, 1e-5) << "the point behind the wall: the wall's depth on its ray";
  EXPECT_NEAR(zp[1], 5.0f, 1e-5);
}

TEST(Eval, QuickRunIsHonest) {
  const std::string out = ssvis::test::temp_dir("eval");
  EvalOptions o;
  o.out = out;
  o.quick = true;
  o.high_points = 300000;
  o.width = o.height = 192;
  o.timing_frames = 2;
  const EvalResult r = run_eval(o);
  ASSERT_EQ(r.scenes.size(), 10u);
  const double low_share = double(r.low_points) / double(r.high_points);
  for (const EvalScene& s : r.scenes) {
    // The reference keeps no truly occluded pixel, and is perfect against itself.
    EXPECT_EQ(s.reference_occluded_kept, 0u) << s.name;
    EXPECT_TRUE(std::isinf(s.reference_self_psnr)) << s.name;
    // Without occlusion estimation every occluded point stays; density
    // removes most of them.
    EXPECT_GT(s.cls_none.occluded, 100u) << s.name;
    EXPECT_DOUBLE_EQ(s.cls_none.see_through(), 1.0) << s.name;
    EXPECT_LT(s.cls_density_fixed.see_through(), 0.6 * s.cls_none.see_through()) << s.name;
    EXPECT_GT(s.density_fixed_psnr, s.none_psnr) << s.name << ": removal must help";
    // The intended densities in the intended regions.
    if (s.density != "low") {
      EXPECT_DOUBLE_EQ(s.high_region_share, 1.0) << s.name;
    }
    if (s.density != "high") {
      EXPECT_NEAR(s.low_region_share, low_share, 0.03) << s.name;
    }
  }
  EXPECT_EQ(r.scenes[0].points, r.high_points) << "A1 is the dense cloud";
  EXPECT_EQ(r.scenes[1].points, r.low_points) << "A2 is the sparse cloud";
  EXPECT_EQ(r.scenes[0].depth_psnr.size(), r.depth_params.size());
  // A1 is the normalization: its peaks are 1 by construction.
  EXPECT_EQ(r.depth_params[size_t(r.scenes[0].depth_peak)], r.depth_p0);
  // Files: the report with a row per scene, the JSON, a crop per scene.
  const std::string md = ssvis::test::read_file(out + "/REPORT.md");
  for (const EvalScene& s : r.scenes) {
    EXPECT_NE(md.find("| " + s.name + " |"), std::string::npos) << s.name;
    EXPECT_TRUE(std::filesystem::exists(out + "/crops/" + s.name + ".png")) << s.name;
  }
  EXPECT_NE(md.find("## Findings"), std::string::npos);
  const auto j = nlohmann::json::parse(ssvis::test::read_file(out + "/eval.json"));
  EXPECT_EQ(j["scenes"].size(), 10u);
  EXPECT_EQ(j["scenes"][0]["reference_self_psnr"], "inf");
  ASSERT_EQ(r.timings.size(), 4u);
  for (const auto& t : r.timings) EXPECT_GT(t.median_ms, 0.0) << t.method;
  // Plots exist exactly when they were made (python3-matplotlib present).
  EXPECT_EQ(std::filesystem::exists(out + "/fig4_psnr_curves.png"), r.plots_written);
  if (r.plots_written) {
    EXPECT_NE(md.find("fig4_psnr_curves.png"), std::string::npos);
  }
}

// The evaluation's numbers do not depend on the thread count: its scenes'
// points are chosen in parallel blocks, and its truth and renders run on
// every thread (one thread, then two).
TEST(Eval, SameNumbersOnOneAndTwoThreads) {
  auto run = [](int threads) {
    const int before = omp_get_max_threads();
    omp_set_num_threads(threads);
    EvalOptions o;
    o.out = ssvis::test::temp_dir("eval_threads" + std::to_string(threads));
    o.quick = true;
    o.high_points = 200000;
    o.width = o.height = 128;
    o.timing_frames = 1;
    o.plots = false;
    EvalResult r = run_eval(o);
    omp_set_num_threads(before);
    return r;
  };
  const EvalResult a = run(1), b = run(2);
  ASSERT_EQ(a.scenes.size(), b.scenes.size());
  auto same = [](const Classification& x, const Classification& y) {
    return x.pixels == y.pixels && x.occluded == y.occluded && x.tp == y.tp && x.fp == y.fp && x.fn == y.fn;
  };
  for (size_t k = 0; k < a.scenes.size(); ++k) {
    const EvalScene &x = a.scenes[k], &y = b.scenes[k];
    EXPECT_EQ(x.points, y.points) << x.name;
    EXPECT_EQ(x.high_region_share, y.high_region_share) << x.name;
    EXPECT_EQ(x.low_region_share, y.low_region_share) << x.name;
    EXPECT_EQ(x.fixed_psnr, y.fixed_psnr) << x.name;
    EXPECT_EQ(x.depth_psnr, y.depth_psnr) << x.name;
    EXPECT_EQ(x.density_psnr, y.density_psnr) << x.name;
    EXPECT_EQ(x.none_psnr, y.none_psnr) << x.name;
    EXPECT_EQ(x.mesh_psnr_depth_best, y.mesh_psnr_depth_best) << x.name;
    EXPECT_EQ(x.mesh_psnr_density_fixed, y.mesh_psnr_density_fixed) << x.name;
    EXPECT_TRUE(same(x.cls_none, y.cls_none)) << x.name;
    EXPECT_TRUE(same(x.cls_depth_best, y.cls_depth_best)) << x.name;
    EXPECT_TRUE(same(x.cls_density_fixed, y.cls_density_fixed)) << x.name;
  }
}
