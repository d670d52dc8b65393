// Micro-benchmarks of each stage (Google Benchmark), on the built-in room at
// 1M points, 1024x1024, view A (and the projection at 10M points too, whose
// 120 MB of positions do not fit a cache, as `ssvis bench` sees it; that
// cloud is made only when BM_Project10M runs, in about 5 s):
//
//   build/bench/ssvis_bench_stages --benchmark_min_time=0.5
//
// Each benchmark runs one stage on the inputs the earlier stages made; the
// whole-frame numbers come from `ssvis bench`.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>

#include "ssvis/bench.hpp"
#include "ssvis/io.hpp"
#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

using namespace ssvis;

namespace {

struct Setup {
  PointCloud cloud;
  PointBatches batches;
  Camera cam;
  PointImage points;
  DepthPyramid pyramid;
  LevelMap levels;
  DensityGrid grid;
  OcclusionMask mask;
  PixelAlbedo albedo;  // as the Renderer holds it
  FillScratch scratch;
  FilledImage filled;
  explicit Setup(size_t count) {
    ScanOptions so;
    so.points = count;
    cloud = scan_scene(make_indoor_scene(), so);
    sort_morton(cloud);
    batches = make_batches(cloud);
    cam = demo_view('A', 1024, 1024);
    project(cloud, cam, points, nullptr, &batches);
    build_depth_pyramid(points, cam, 8, pyramid);
    level_map_density(pyramid, DensityOptions{}, grid, levels);
    estimate_occlusion(pyramid, levels, kDefaultThreshold, mask);
    pixel_albedo(cloud, points, AlbedoSource::Color, 0, 1, albedo);
    fill(points, mask, albedo, FillOptions{}, scratch, filled);
  }
};

Setup& setup() {
  static Setup s(1'000'000);
  return s;
}

void BM_Project(benchmark::State& st) {
  Setup& s = setup();
  for (auto _ : st) project(s.cloud, s.cam, s.points, nullptr, &s.batches);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(s.cloud.size()));
}
BENCHMARK(BM_Project)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Project10M(benchmark::State& st) {
  static Setup s(10'000'000);
  for (auto _ : st) project(s.cloud, s.cam, s.points, nullptr, &s.batches);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(s.cloud.size()));
}
BENCHMARK(BM_Project10M)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Pyramid(benchmark::State& st) {
  Setup& s = setup();
  for (auto _ : st) build_depth_pyramid(s.points, s.cam, 8, s.pyramid);
}
BENCHMARK(BM_Pyramid)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_LevelsDepth(benchmark::State& st) {
  Setup& s = setup();
  for (auto _ : st) level_map_depth(s.points, s.pyramid, kDefaultDepthP, 7, s.levels);
}
BENCHMARK(BM_LevelsDepth)->Unit(benchmark::kMillisecond)->UseRealTime();

// Arg 1: the level map per pixel; 0: per cell, as the renderer asks for it.
void BM_LevelsDensity(benchmark::State& st) {
  Setup& s = setup();
  DensityOptions o;
  o.per_pixel = st.range(0) != 0;
  LevelMap levels;
  for (auto _ : st) level_map_density(s.pyramid, o, s.grid, levels);
}
BENCHMARK(BM_LevelsDensity)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

// The occlusion test on the density rule's levels, per pixel (Arg 1) or per
// cell (0, the renderer's).
void BM_OcclusionDensity(benchmark::State& st) {
  Setup& s = setup();
  DensityOptions o;
  o.per_pixel = st.range(0) != 0;
  LevelMap levels;
  level_map_density(s.pyramid, o, s.grid, levels);
  for (auto _ : st) estimate_occlusion(s.pyramid, levels, kDefaultThreshold, s.mask);
}
BENCHMARK(BM_OcclusionDensity)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Occlusion(benchmark::State& st) {
  Setup& s = setup();
  level_map_fixed(s.points, int(st.range(0)), s.levels);
  for (auto _ : st) estimate_occlusion(s.pyramid, s.levels, kDefaultThreshold, s.mask);
}
BENCHMARK(BM_Occlusion)->Arg(2)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Fill(benchmark::State& st) {
  Setup& s = setup();
  FillOptions o;
  o.background_sectors = int(st.range(0));
  for (auto _ : st) fill(s.points, s.mask, s.albedo, o, s.scratch, s.filled);
}
BENCHMARK(BM_Fill)->Arg(0)->Arg(7)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Shade(benchmark::State& st) {
  Setup& s = setup();
  Image<Rgb8> out;
  Image<float> log_depth;
  ShadeOptions o;
  o.edl = st.range(0) != 0;
  for (auto _ : st) shade(s.filled, o, log_depth, out);
}
BENCHMARK(BM_Shade)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// Fill and shade without lighting (the background test on, as rendered):
// /0 the two stages one after the other, /1 in one pass (fill_and_shade).
void BM_FillShade(benchmark::State& st) {
  Setup& s = setup();
  FilledImage filled;
  Image<Rgb8> out;
  Image<float> log_depth;
  const ShadeOptions o;
  const FillOptions fo;
  for (auto _ : st) {
    if (st.range(0) == 0) {
      fill(s.points, s.mask, s.albedo, fo, s.scratch, filled);
      shade(filled, o, log_depth, out);
    } else {
      fill_and_shade(s.points, s.mask, s.albedo, fo, o, s.scratch, log_depth, filled, out);
    }
  }
}
BENCHMARK(BM_FillShade)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Floors(benchmark::State& st) {
  Setup& s = setup();
  BenchFloors f;
  for (auto _ : st) f = measure_floors(s.cloud, 1024, 1024);
  st.counters["stream_ms"] = f.stream_ms;
  st.counters["framebuffer_ms"] = f.framebuffer_ms;
}
BENCHMARK(BM_Floors)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// The output, not a stage: the frame's color image (Arg 0) or its mask
// (Arg 1) written as PNG, as `ssvis render --color` and `--mask` write them
// after each view (into /tmp; bytes_per_second: the image's raw bytes).
void BM_WritePng(benchmark::State& st) {
  Setup& s = setup();
  const bool mask = st.range(0) == 1;
  Image<Rgb8> color(s.cam.width, s.cam.height);
  Image<uint8_t> codes(s.cam.width, s.cam.height);
  for (size_t i = 0; i < color.data.size(); ++i) {
    const float w = std::min(s.filled.weight.data[i], 1.0f);
    color.data[i] = Rgb8{uint8_t(255 * w * s.filled.color.data[i].x), uint8_t(255 * w * s.filled.color.data[i].y),
                         uint8_t(255 * w * s.filled.color.data[i].z)};
    codes.data[i] = s.mask.code.data[i];
  }
  const std::string path = "/tmp/ssvis_bench_write.png";
  for (auto _ : st) mask ? write_png(path, codes) : write_png(path, color);
  std::remove(path.c_str());
  st.SetBytesProcessed(int64_t(st.iterations()) * int64_t(color.data.size()) * (mask ? 1 : 3));
}
BENCHMARK(BM_WritePng)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
