// The evaluation: the experiment of Morishima & Ogawa on the built-in room,
// with exact ground truth (the room's boxes are its mesh).
//
//   EvalOptions o; o.out = "out/eval";
//   EvalResult r = run_eval(o);   // writes REPORT.md, eval.json, images
//
// Metrics are also exposed one by one for tests and tools.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/image.hpp"
#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

namespace ssvis {

// ---- metrics (src/eval/metrics.cpp)

// True-surface depth for each pixel: the view-space depth where the ray
// through the pixel centre first meets a box; 0 where it meets none.
Image<float> mesh_depth(const Scene& scene, const Camera& camera);

// True-surface depth along each point's own ray (the mesh depth at the
// point's exact image position), view-space; +inf where no surface.
std::vector<float> mesh_depth_at_points(const Scene& scene, const PointCloud& cloud,
                                        const Camera& camera);

// PSNR in dB of depth map `a` against reference `b`, both divided by `far`
// (scene units) first: 10 log10(1 / mean((a - b)^2 / far^2)) over every
// pixel. +infinity when they are equal.
double depth_psnr(const Image<float>& a, const Image<float>& b, double far);

// Removal against the truth over the pixels that hold a point: "positive"
// is truly occluded.
struct Classification {
  size_t pixels = 0, occluded = 0;   // pixels with a point; truly occluded among them
  size_t tp = 0, fp = 0, fn = 0;     // removed & occluded, removed & visible, kept & occluded
  double precision() const;          // tp / (tp + fp); 1 when nothing is removed
  double recall() const;             // tp / (tp + fn); 1 when nothing is occluded
  double f1() const;
  double see_through() const;        // fn / occluded: occluded points left visible
};

// `occluded[i]` is the truth for the point of pixel i (1 = occluded).
Classification classify(const Image<uint8_t>& mask, const std::vector<uint8_t>& occluded_pixel);

// ---- the experiment (src/eval/eval.cpp)

struct EvalOptions {
  std::string out = "out/eval";
  bool quick = false;            // smaller clouds and images, fewer sweep steps and frames
  size_t high_points = 0;        // 0: 10M (quick: 1M)
  size_t low_points = 0;         // 0: high / 10
  int width = 0, height = 0;     // 0: 1024 (quick: 384)
  int timing_frames = 0;         // 0: 30 (quick: 5)
  uint64_t seed = 1;
  double eps = 0.005;            // truth: occluded when zp - zm > eps, scene units
  double density_fixed = 1.2;    // the normalized p'^ compared against tuned depth
  double e = kDefaultFrontE;     // density rule's front threshold, scene units
  double e_cells = kDefaultFrontECells;  // density rule: cell-relative threshold; 0: use e
  bool plots = true;             // run tools/plot_eval.py when python3 + matplotlib exist
  std::string tools_dir;         // where plot_eval.py lives; empty: next to the binary's source
  std::function<void(const std::string&)> progress;  // one line per step; may be empty
};

struct EvalScene {
  std::string name;       // "A1" ..
  char view = 'A';
  std::string density;    // description, e.g. "low table + high elsewhere"
  size_t points = 0;
  // Share of the high cloud's points kept in the region meant to be high /
  // low (1 and low/high by construction).
  double high_region_share = 0, low_region_share = 0;
  // Sweeps: parameter value -> depth PSNR against the reference (dB).
  std::vector<double> fixed_psnr, depth_psnr, density_psnr;
  double none_psnr = 0;
  // Index of the best value in each sweep.
  int fixed_peak = 0, depth_peak = 0, density_peak = 0;
  // Stricter score: final depth against the mesh depth, at each method's
  // default / best setting.
  double mesh_psnr_none = 0, mesh_psnr_depth_best = 0, mesh_psnr_density_fixed = 0;
  Classification cls_none, cls_depth_best, cls_density_fixed;
  double density_fixed_psnr = 0;  // density at p'^ = density_fixed
  double reference_self_psnr = 0; // the reference against itself (+inf)
  size_t reference_occluded_kept = 0;  // truly occluded pixels kept in the reference (0)
};

struct EvalResult {
  std::vector<double> fixed_params, depth_params, density_params;
  double depth_p0 = 0, density_p0 = 0;  // peaks on A1, the normalization
  std::vector<EvalScene> scenes;
  struct Timing {
    std::string method;
    double median_ms = 0, p10_ms = 0, p90_ms = 0;
  };
  std::vector<Timing> timings;
  int width = 0, height = 0;
  size_t high_points = 0, low_points = 0;
  std::string report_path;
  bool plots_written = false;
};

// Runs the whole experiment and writes out/REPORT.md, out/eval.json and the
// images. Throws Error(Output) when the folder cannot be written.
EvalResult run_eval(const EvalOptions& options);

}  // namespace ssvis
