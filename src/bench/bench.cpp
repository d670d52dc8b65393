// The benchmark (see bench.hpp). Floors are the best of several runs; frame
// statistics are medians and the 10th/90th percentiles.
#include "ssvis/bench.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "ssvis/error.hpp"
#include "ssvis/scene.hpp"
#include "ssvis/timer.hpp"
#ifdef SSVIS_HAVE_GL
#include "ssvis/gl.hpp"
#endif

namespace ssvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Resident set size in MiB, 0 where /proc/self/status cannot be read.
double resident_mib() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0;
  char line[256];
  double kib = 0;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "VmRSS:", 6) == 0) kib = std::atof(line + 6);
  std::fclose(f);
  return kib / 1024.0;
}

// The XOR of words [i0, i1) of w: what the stream floor reads. The words go
// to 64 independent lanes (8 vectors of 8 with AVX2). Until the fifteenth
// round the floor summed the positions as floats (one vector of 8 partial
// sums), 5-10% slower for the same bytes: in one process, alternating,
// 2.58 -> 2.34, 2.60 -> 2.40, 2.36 -> 2.04 ms (docs/performance.md).
uint32_t xor_words(const uint32_t* w, int64_t i0, int64_t i1) {
  constexpr int kLanes = 64;
  uint32_t acc[kLanes] = {};
  int64_t i = i0;
  for (; i + kLanes <= i1; i += kLanes)
#pragma omp simd
    for (int j = 0; j < kLanes; ++j) acc[j] ^= w[i + j];
  uint32_t r = 0;
  for (; i < i1; ++i) r ^= w[i];
  for (uint32_t a : acc) r ^= a;
  return r;
}

Spread spread(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  auto q = [&](double f) { return v[std::min(v.size() - 1, size_t(f * double(v.size() - 1) + 0.5))]; };
  return Spread{q(0.5), q(0.1), q(0.9)};
}

}  // namespace

std::vector<Camera> bench_path(const PointCloud& cloud, bool room_path, int n, int w, int h) {
  std::vector<Camera> path;
  if (room_path) {
    for (int i = 0; i < n; ++i) {
      // An ellipse through the room at eye height, looking across it.
      const double a = 2 * kPi * (n > 1 ? double(i) / double(n) : 0.0);
      const Vec3d eye{4.0 + 2.4 * std::cos(a), 3.0 + 1.7 * std::sin(a), 1.6};
      const Vec3d target{4.0 - 1.5 * std::cos(a + 0.6), 3.0 - 1.2 * std::sin(a + 0.6), 0.8};
      path.push_back(look_at(eye, target, {0, 0, 1}, 60, w, h));
    }
    return path;
  }
  // An orbit of +-30 degrees around the default framing (the framing and
  // the bounds each take a pass over the cloud: once for the path).
  const Camera base = frame_cloud(cloud, w, h);
  const Bounds b = cloud.bounds();
  const Vec3d c{(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, (b.min[2] + b.max[2]) / 2};
  const Vec3d e = base.eye();
  const double dx = e[0] - c[0], dy = e[1] - c[1];
  for (int i = 0; i < n; ++i) {
    const double a = (kPi / 6) * std::sin(2 * kPi * (n > 1 ? double(i) / double(n) : 0.0));
    const Vec3d eye{c[0] + dx * std::cos(a) - dy * std::sin(a), c[1] + dx * std::sin(a) + dy * std::cos(a), e[2]};
    Camera cam = look_at(eye, c, {0, 0, 1}, 60, w, h);
    cam.near = base.near;
    path.push_back(cam);
  }
  return path;
}

BenchFloors measure_floors(const PointCloud& cloud, int w, int h) {
  // The best of 20 runs each (about 40 ms at 10M points): with 5, the stream
  // floor on the 2-core VM ranged from 1.65 to 2.45 ms between runs.
  constexpr int kFloorRuns = 20;
  BenchFloors f;
  // Stream: read every position once (what the projection must read), and
  // the colors or intensities that the keys carry at the default options,
  // which the bench renders with (frame_payload).
  const uint32_t* p = reinterpret_cast<const uint32_t*>(cloud.positions.data());  // the floats' bits
  const int64_t n = int64_t(cloud.size()) * 3;
  const Payload carried = frame_payload(RenderOptions{}, choose_shading(cloud, ShadeMode::Auto).source);
  const uint32_t* col = carried_words(cloud, carried);
  const int64_t nc = col ? int64_t(cloud.size()) : 0;
  f.stream_bytes = double(n) * sizeof(float) + double(nc) * sizeof(uint32_t);
  // Each thread's time for its share too (the best of the runs for each):
  // unequal threads make every evenly split stage wait for the slowest.
  double best = 1e300;
  volatile uint32_t sink = 0;
  const int T = std::max(1, omp_get_max_threads());
  f.thread_stream_ms.assign(size_t(T), 1e300);
  std::vector<double> mine(size_t(T), 0.0);
  for (int rep = 0; rep < kFloorRuns; ++rep) {
    Timer t;
    uint32_t all = 0;
    int ran = 0;
#pragma omp parallel num_threads(T) reduction(^ : all)
    {
      const int k = omp_get_thread_num(), nt = omp_get_num_threads();
      if (k == 0) ran = nt;
      const double start = omp_get_wtime();
      all ^= xor_words(p, n * k / nt, n * (k + 1) / nt) ^ xor_words(col, nc * k / nt, nc * (k + 1) / nt);
      mine[size_t(k)] = 1e3 * (omp_get_wtime() - start);
    }
    best = std::min(best, t.ms());
    sink = sink ^ all;
    if (ran == T)
      for (int k = 0; k < T; ++k) f.thread_stream_ms[size_t(k)] = std::min(f.thread_stream_ms[size_t(k)], mine[size_t(k)]);
  }
  f.stream_ms = best;
  if (f.thread_stream_ms[0] >= 1e300) f.thread_stream_ms.clear();  // fewer threads than asked each time
  // Frame buffers: the per-pixel state of one frame (key 8, depth 4, index
  // 4, position 12, albedo 12, fill 4 x 4 + 4, mask 1, color 3 bytes),
  // written once and read once.
  const size_t px = size_t(w) * size_t(h), bytes_per_px = 8 + 4 + 4 + 12 + 12 + 20 + 1 + 3;
  std::vector<uint64_t> buf((px * bytes_per_px + 7) / 8);
  f.framebuffer_bytes = double(buf.size() * 8);
  best = 1e300;
  for (int rep = 0; rep < kFloorRuns; ++rep) {
    Timer t;
    const int64_t m = int64_t(buf.size());
    uint64_t acc = 0;
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < m; ++i) buf[size_t(i)] = uint64_t(i) ^ uint64_t(rep);
#pragma omp parallel for schedule(static) reduction(^ : acc)
    for (int64_t i = 0; i < m; ++i) acc ^= buf[size_t(i)];
    best = std::min(best, t.ms());
    sink = sink ^ uint32_t(acc);
  }
  f.framebuffer_ms = best;
  return f;
}

void check_bench_cameras(const BenchOptions& o, const std::string& what) {
  for (size_t i = 0; i < o.cameras.size(); ++i)
    if (o.cameras[i].width != o.width || o.cameras[i].height != o.height)
      fail_usage(what + ": camera " + std::to_string(i) + " is " + std::to_string(o.cameras[i].width) + "x" +
                 std::to_string(o.cameras[i].height) + ", not the bench's " + std::to_string(o.width) + "x" +
                 std::to_string(o.height) + " (the floors are for one size)");
}

BenchResult run_bench(const PointCloud& cloud, const BenchOptions& o) {
  BenchResult r;
  r.points = cloud.size();
  r.width = o.width;
  r.height = o.height;
  r.frames = o.frames;
  r.threads = thread_count();
  r.backend = o.backend;
  r.points_mib = double(cloud.positions.size() * sizeof(Vec3f) + cloud.colors.size() * 4 +
                        cloud.intensity.size() * 4) / (1 << 20);
  std::vector<Camera> path;
  if (o.cameras.empty()) {
    path = bench_path(cloud, o.room_path, o.frames, o.width, o.height);
  } else {
    check_bench_cameras(o, "bench");
    for (int i = 0; i < o.frames; ++i) path.push_back(o.cameras[size_t(i) % o.cameras.size()]);
  }
  const double rss0 = resident_mib();
  std::unique_ptr<FrameRenderer> renderer = make_renderer(cloud, o.backend);
  r.device = renderer->describe();
  if (auto* cpu = dynamic_cast<Renderer*>(renderer.get()); cpu && o.huge_pages) {
    const Timer t;
    r.huge_pages_asked = true;
    r.huge_pages = cpu->use_huge_pages();
    r.huge_pages_s = t.ms() / 1e3;
  }
  auto floors = [&] {
#ifdef SSVIS_HAVE_GL
    if (auto* gl = dynamic_cast<GlRenderer*>(renderer.get())) return gl->measure_floors(o.width, o.height);
#endif
    return measure_floors(cloud, o.width, o.height);
  };
  r.floors = floors();
  // The methods take turns view by view (each camera drawn with every
  // method before the next), so that the VM's drift falls on all of them
  // alike and their ratios hold (one method after another, the density /
  // depth ratio moved with the minute each ran in).
  struct Times {
    std::vector<double> total, project, pyramid, levels, occlusion, fill, shade;
    bool shaded_in_fill = true, filled_depth = true;
    int quarters = 0;
  };
  std::vector<Times> times(o.methods.size());
  auto options = [&o](Method m) {
    RenderOptions ro;
    ro.method = m;
    ro.fill.depth = o.filled_depth;
    return ro;
  };
  // Frames are drawn, not read back: what a viewer pays per frame.
  for (Method m : o.methods) renderer->draw(path[0], options(m));  // warm up
  for (int i = 0; i < o.frames; ++i)
    for (size_t k = 0; k < o.methods.size(); ++k) {
      renderer->draw(path[size_t(i)], options(o.methods[k]));
      const RenderStats& s = renderer->stats();
      Times& t = times[k];
      t.shaded_in_fill &= s.shaded_in_fill;
      t.filled_depth &= s.filled_depth;
      t.quarters += s.project.scattered_by_quarters;
      t.total.push_back(s.ms_total), t.project.push_back(s.ms_project), t.pyramid.push_back(s.ms_pyramid);
      t.levels.push_back(s.ms_levels), t.occlusion.push_back(s.ms_occlusion), t.fill.push_back(s.ms_fill);
      t.shade.push_back(s.ms_shade);
      if (o.on_frame) o.on_frame(i, o.methods[k], s);
    }
  for (size_t k = 0; k < o.methods.size(); ++k) {
    const Times& t = times[k];
    BenchMethod b;
    b.method = o.methods[k];
    b.total = spread(t.total), b.project = spread(t.project), b.pyramid = spread(t.pyramid);
    b.levels = spread(t.levels), b.occlusion = spread(t.occlusion), b.fill = spread(t.fill);
    b.shade = spread(t.shade);
    b.frame_ms = t.total;
    b.shaded_in_fill = t.shaded_in_fill && o.frames > 0;
    b.filled_depth = t.filled_depth;
    b.scattered_by_quarters = t.quarters;
    b.fps = 1000.0 / b.total.median;
    b.points_per_s = double(cloud.size()) / (b.total.median / 1000.0);
    r.methods.push_back(b);
  }
  // The floors' buffer is freed by now (large blocks go back to the system).
  const double rss1 = resident_mib();
  r.frame_state_mib = rss0 > 0 && rss1 > 0 ? std::max(0.0, rss1 - rss0) : 0.0;
  if (auto* cpu = dynamic_cast<Renderer*>(renderer.get()))
    r.buffers_mib = double(cpu->memory_bytes()) / (1 << 20);
  // The floors again, after the frames (and after the memory figures): the
  // VM's speed drifts, and the floor is the best the machine managed.
  const BenchFloors again = floors();
  r.floors.stream_ms_before = r.floors.stream_ms;
  r.floors.stream_ms_after = again.stream_ms;
  r.floors.stream_ms = std::min(r.floors.stream_ms, again.stream_ms);
  r.floors.framebuffer_ms = std::min(r.floors.framebuffer_ms, again.framebuffer_ms);
  if (again.thread_stream_ms.size() == r.floors.thread_stream_ms.size())
    for (size_t k = 0; k < again.thread_stream_ms.size(); ++k)
      r.floors.thread_stream_ms[k] = std::min(r.floors.thread_stream_ms[k], again.thread_stream_ms[k]);
  return r;
}

}  // namespace ssvis
