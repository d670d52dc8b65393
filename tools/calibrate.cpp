// Calibration of the default parameters on the built-in scene.
//
//   ssvis_calibrate [--size N] [--points N,N,...]
//
// For each scan density and both demo views, sweeps each rule's parameter
// (and the threshold) and prints, against the scene's true surfaces, the
// see-through rate (occluded points kept / occluded points on pixels), the
// wrong-removal rate (visible points removed / visible points on pixels) and
// the F1 score of "occluded". docs/calibration.md records the run that chose
// the defaults.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

using namespace ssvis;

namespace {

struct Score {
  double see_through = 0, wrong = 0, f1 = 0;
};

Score score(const Renderer& r, const Frame& f, const std::vector<uint8_t>& truth) {
  size_t tp = 0, fp = 0, fn = 0, occ = 0, vis = 0;
  const auto& idx = r.points().index.data;
  for (size_t i = 0; i < idx.size(); ++i) {
    if (idx[i] == kNoPoint) continue;
    const bool o = truth[idx[i]] != 0, removed = f.mask.data[i] == kMaskRemoved;
    occ += o, vis += !o;
    tp += o && removed, fp += !o && removed, fn += o && !removed;
  }
  Score s;
  s.see_through = occ ? double(fn) / double(occ) : 0;
  s.wrong = vis ? double(fp) / double(vis) : 0;
  s.f1 = tp ? 2.0 * double(tp) / double(2 * tp + fp + fn) : 0;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  int size = 1024;
  std::vector<size_t> densities = {1'000'000, 250'000};
  std::vector<double> thresholds = {0.12};
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--size")) size = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--points")) {
      densities.clear();
      for (char* t = std::strtok(argv[i + 1], ","); t; t = std::strtok(nullptr, ",")) densities.push_back(std::strtoull(t, nullptr, 10));
    }
    if (!std::strcmp(argv[i], "--thresholds")) {
      thresholds.clear();
      for (char* t = std::strtok(argv[i + 1], ","); t; t = std::strtok(nullptr, ",")) thresholds.push_back(std::atof(t));
    }
  }
  const Scene scene = make_indoor_scene();
  struct Sweep {
    Method m;
    std::vector<double> params;
  };
  const std::vector<Sweep> sweeps = {
      {Method::Fixed, {0, 1, 2, 3, 4, 5}},
      {Method::Depth, {75, 106, 150, 212, 300, 424, 600, 849, 1200, 1697, 2400}},
      {Method::Density, {1.5, 2.1, 3, 4.2, 5, 6, 8.5, 12}},
  };
  std::printf("%9s %4s %6s %8s %8s %8s %8s %8s\n", "points", "view", "thr", "method", "param",
              "see-thr", "wrong", "F1");
  for (size_t n : densities) {
    ScanOptions so;
    so.points = n;
    const PointCloud cloud = scan_scene(scene, so);
    Renderer r(cloud);
    for (char view : {'A', 'B'}) {
      const Camera cam = demo_view(view, size, size);
      const auto truth = true_occluded(scene, cloud, cam);
      for (double thr : thresholds)
        for (const Sweep& sw : sweeps)
          for (double p : sw.params) {
            RenderOptions o;
            o.method = sw.m;
            o.param = p;
            o.threshold = thr;
            o.winners = true;  // scored point by point
            const Frame& f = r.render(cam, o);
            const Score s = score(r, f, truth);
            std::printf("%9zu %4c %6.3f %8s %8g %7.1f%% %7.2f%% %8.4f\n", n, view, thr,
                        method_name(sw.m), p, 100 * s.see_through, 100 * s.wrong, s.f1);
          }
      std::fflush(stdout);
    }
  }
  return 0;
}
