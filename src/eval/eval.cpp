// The evaluation of Morishima & Ogawa's experiment on the built-in room (see
// eval.hpp and docs/evaluation.md): ten scenes of mixed density, two views,
// parameter sweeps of each rule scored by depth PSNR against a reference made
// from the dense cloud with the true occluded points removed.
#include "ssvis/eval.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <sstream>

#include "ssvis/error.hpp"
#include "ssvis/io.hpp"
#include "ssvis/timer.hpp"

#ifndef SSVIS_SOURCE_DIR
#define SSVIS_SOURCE_DIR "."
#endif

namespace ssvis {
namespace {

namespace fs = std::filesystem;

// Which points of the dense cloud a scene keeps at full density.
enum class HighRegion { All, None, LeftHalf, AllButTable, AllButDesk, DeskOnly };

struct SceneSpec {
  const char* name;
  char view;
  HighRegion high;
  const char* density;
};

const SceneSpec kScenes[] = {
    {"A1", 'A', HighRegion::All, "high"},
    {"A2", 'A', HighRegion::None, "low"},
    {"A3", 'A', HighRegion::LeftHalf, "high left half of the image + low right half"},
    {"A4", 'A', HighRegion::AllButTable, "low table + high elsewhere"},
    {"A5", 'A', HighRegion::AllButDesk, "low desk + high elsewhere"},
    {"A6", 'A', HighRegion::DeskOnly, "high desk + low elsewhere"},
    {"B1", 'B', HighRegion::All, "high"},
    {"B2", 'B', HighRegion::None, "low"},
    {"B3", 'B', HighRegion::AllButDesk, "low desk + high elsewhere"},
    {"B4", 'B', HighRegion::DeskOnly, "high desk + low elsewhere"},
};

std::string fmt(double v, int prec = 2) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(prec);
  o << v;
  return o.str();
}

std::string fmtg(double v) {
  std::ostringstream o;
  o.precision(3);
  o << v;
  return o.str();
}

int argmax(const std::vector<double>& v) {
  return int(std::max_element(v.begin(), v.end()) - v.begin());
}

// One view's ground truth and reference.
struct ViewTruth {
  Camera cam;
  std::vector<uint8_t> occluded;  // per point of the dense cloud
  Image<float> mesh;              // true depth per pixel centre
  double far = 1;                 // normalization: farthest true depth in view
  Image<float> ref_depth;
  Image<Rgb8> ref_color;
  size_t ref_occluded_kept = 0;
};

// Projects `cloud`, keeps the points whose truth is visible, fills: the
// paper's reference image.
void make_reference(const PointCloud& cloud, ViewTruth& v, const FillOptions& fo) {
  PointImage img;
  project(cloud, v.cam, img);
  OcclusionMask mask;
  keep_all(img, mask);
  for (size_t i = 0; i < mask.code.size(); ++i)
    if (img.index.data[i] != kNoPoint && v.occluded[img.index.data[i]]) mask.code.data[i] = kMaskRemoved;
  for (size_t i = 0; i < mask.code.size(); ++i)
    if (mask.code.data[i] == kMaskKept && v.occluded[img.index.data[i]]) ++v.ref_occluded_kept;
  Image<Vec3f> albedo;
  pixel_albedo(cloud, img, AlbedoSource::Color, 0, 1, albedo);
  FillScratch s;
  FilledImage f;
  fill(img, mask, albedo, fo, s, f);
  v.ref_depth = f.depth;
  shade(f, ShadeOptions{}, v.ref_color);
}

// A crop of `im` at (x0, y0), t x t pixels, scaled by `k`, pasted at column
// `col` of `out`.
void paste(const Image<Rgb8>& im, int x0, int y0, int t, int k, int col, Image<Rgb8>& out) {
  for (int y = 0; y < t * k; ++y)
    for (int x = 0; x < t * k; ++x) {
      const int sx = std::min(im.width - 1, x0 + x / k), sy = std::min(im.height - 1, y0 + y / k);
      out.at(col * (t * k + 4) + x, y) = im.at(sx, sy);
    }
}

std::string find_python() {
  for (const char* p : {"/usr/bin/python3", "/usr/local/bin/python3"})
    if (fs::exists(p)) return p;
  return "python3";
}

}  // namespace

EvalResult run_eval(const EvalOptions& opt) {
  auto say = [&](const std::string& s) {
    if (opt.progress) opt.progress(s);
  };
  EvalResult R;
  R.high_points = opt.high_points ? opt.high_points : (opt.quick ? 1'000'000 : 10'000'000);
  R.low_points = opt.low_points ? opt.low_points : R.high_points / 10;
  R.width = opt.width ? opt.width : (opt.quick ? 384 : 1024);
  R.height = opt.height ? opt.height : R.width;
  const int frames = opt.timing_frames ? opt.timing_frames : (opt.quick ? 5 : 30);
  if (R.low_points == 0 || R.low_points > R.high_points)
    fail_usage("the low-density cloud must have 1 .. " + std::to_string(R.high_points) + " points");
  std::error_code ec;
  fs::create_directories(fs::path(opt.out) / "crops", ec);
  if (ec) fail_output(opt.out + ": cannot create folder: " + ec.message());

  // Sweeps around the defaults, log spaced (depth: 1/32 .. 8 times the
  // default in steps of sqrt 2; density: 1/4 .. 4 times in steps of 2^(1/4),
  // a narrower range since p' enters as a square root of a count); every
  // other step when quick.
  const int step = opt.quick ? 2 : 1;
  for (int k = -10; k <= 6; k += step) R.depth_params.push_back(kDefaultDepthP * std::pow(2.0, k / 2.0));
  for (int k = -8; k <= 8; k += step) R.density_params.push_back(kDefaultDensityP * std::pow(2.0, k / 4.0));
  for (int l = 0; l <= 6; ++l) R.fixed_params.push_back(l);

  // ---- the clouds
  Timer total;
  say("scanning the room: " + std::to_string(R.high_points) + " points");
  const Scene room = make_indoor_scene();
  ScanOptions so;
  so.points = R.high_points;
  so.seed = opt.seed;
  std::vector<uint16_t> labels;
  PointCloud high = scan_scene(room, so, &labels);
  {
    const std::vector<uint32_t> order = sort_morton(high);  // faster projection
    std::vector<uint16_t> l(labels.size());
    for (size_t i = 0; i < order.size(); ++i) l[i] = labels[order[i]];
    labels.swap(l);
  }
  // The low-density cloud: a seeded random subset of the dense one.
  std::vector<uint8_t> in_low(high.size(), 0);
  {
    std::vector<uint32_t> perm(high.size());
    std::iota(perm.begin(), perm.end(), 0u);
    std::mt19937_64 rng(opt.seed * 7919 + 1);
    for (size_t i = 0; i < R.low_points; ++i) {
      std::uniform_int_distribution<size_t> pick(i, perm.size() - 1);
      std::swap(perm[i], perm[pick(rng)]);
      in_low[perm[i]] = 1;
    }
  }
  std::vector<uint8_t> box_table(room.boxes.size()), box_desk(room.boxes.size());
  for (size_t b = 0; b < room.boxes.size(); ++b)
    box_table[b] = room.boxes[b].label == "table", box_desk[b] = room.boxes[b].label == "desk";

  FillOptions fo;
  fo.background_sectors = 0;  // the paper fills every pixel

  // ---- per view: truth and reference
  ViewTruth views[2];
  for (int vi = 0; vi < 2; ++vi) {
    const char view = vi ? 'B' : 'A';
    say(std::string("view ") + view + ": ground truth and reference");
    ViewTruth& v = views[vi];
    v.cam = demo_view(view, R.width, R.height);
    const std::vector<float> zm = mesh_depth_at_points(room, high, v.cam);
    v.occluded.assign(high.size(), 0);
    const Mat4d& m = v.cam.world_to_camera;
#pragma omp parallel for schedule(static)
    for (size_t i = 0; i < high.size(); ++i) {
      const Vec3f p = high.positions[i];
      const double z = m[8] * (high.offset[0] + p.x) + m[9] * (high.offset[1] + p.y) +
                       m[10] * (high.offset[2] + p.z) + m[11];
      v.occluded[i] = z - zm[i] > opt.eps ? 1 : 0;
    }
    v.mesh = mesh_depth(room, v.cam);
    v.far = *std::max_element(v.mesh.data.begin(), v.mesh.data.end());
    make_reference(high, v, fo);
  }

  // ---- the scenes
  std::vector<Image<Rgb8>> crop_strips;
  for (const SceneSpec& spec : kScenes) {
    ViewTruth& v = views[spec.view == 'B'];
    EvalScene es;
    es.name = spec.name;
    es.view = spec.view;
    es.density = spec.density;
    // Which dense points are in the "high" region of this scene.
    const Mat4d& m = v.cam.world_to_camera;
    auto high_here = [&](size_t i) {
      switch (spec.high) {
        case HighRegion::All: return true;
        case HighRegion::None: return false;
        case HighRegion::AllButTable: return !box_table[labels[i]];
        case HighRegion::AllButDesk: return !box_desk[labels[i]];
        case HighRegion::DeskOnly: return box_desk[labels[i]] != 0;
        case HighRegion::LeftHalf: {
          const Vec3f p = high.positions[i];
          const double w[3] = {high.offset[0] + p.x, high.offset[1] + p.y, high.offset[2] + p.z};
          const double x = m[0] * w[0] + m[1] * w[1] + m[2] * w[2] + m[3];
          const double z = m[8] * w[0] + m[9] * w[1] + m[10] * w[2] + m[11];
          return z > 0 && v.cam.fx * x / z + v.cam.cx < R.width / 2.0;
        }
      }
      return true;
    };
    // The scene's points, in the dense cloud's order: each block of points
    // counted in parallel, then written from its offset.
    PointCloud sc;
    sc.offset = high.offset;
    std::vector<uint32_t> from;  // scene point -> dense point
    // The region shares count the points written, so that the report's
    // "1 and 0.1 by construction" is checked against what the scene holds.
    size_t n_high = 0, kept_high = 0, kept_low = 0;
    constexpr int64_t kBlock = 1 << 16;
    const int64_t blocks = (int64_t(high.size()) + kBlock - 1) / kBlock;
    auto block_end = [&](int64_t b) { return std::min(high.size(), size_t((b + 1) * kBlock)); };
    std::vector<size_t> block_start(size_t(blocks) + 1, 0);
    std::vector<uint8_t> in_high(high.size());
#pragma omp parallel for schedule(static) reduction(+ : n_high)
    for (int64_t b = 0; b < blocks; ++b) {
      size_t kept = 0;
      for (size_t i = size_t(b * kBlock); i < block_end(b); ++i) {
        const bool hr = high_here(i);
        in_high[i] = hr;
        n_high += hr;
        kept += hr || in_low[i];
      }
      block_start[size_t(b) + 1] = kept;
    }
    for (size_t b = 0; b < size_t(blocks); ++b) block_start[b + 1] += block_start[b];
    const size_t n_low = high.size() - n_high;
    sc.positions.resize(block_start.back());
    sc.colors.resize(block_start.back());
    from.resize(block_start.back());
#pragma omp parallel for schedule(static) reduction(+ : kept_high, kept_low)
    for (int64_t b = 0; b < blocks; ++b) {
      size_t at = block_start[size_t(b)];
      for (size_t i = size_t(b * kBlock); i < block_end(b); ++i)
        if (in_high[i] || in_low[i]) {
          kept_high += in_high[i];
          kept_low += !in_high[i];
          sc.positions[at] = high.positions[i];
          sc.colors[at] = high.colors[i];
          from[at++] = uint32_t(i);
        }
    }
    es.points = sc.size();
    es.high_region_share = n_high ? double(kept_high) / double(n_high) : 0;
    es.low_region_share = n_low ? double(kept_low) / double(n_low) : 0;
    es.reference_occluded_kept = v.ref_occluded_kept;
    es.reference_self_psnr = depth_psnr(v.ref_depth, v.ref_depth, v.far);

    Renderer r(sc);
    auto render = [&](Method method, double param) -> const Frame& {
      RenderOptions o;
      o.method = method;
      o.param = param;
      o.fill = fo;
      o.e = opt.e;
      o.e_cells = opt.e_cells;
      o.winners = true;  // scored point by point (truth_of_pixels)
      return r.render(v.cam, o);
    };
    // The truth for the point on each pixel of the last render.
    std::vector<uint8_t> occ_pixel;
    auto truth_of_pixels = [&]() -> const std::vector<uint8_t>& {
      const auto& idx = r.points().index.data;
      occ_pixel.resize(idx.size());
#pragma omp parallel for schedule(static)
      for (size_t i = 0; i < idx.size(); ++i) occ_pixel[i] = idx[i] != kNoPoint ? v.occluded[from[idx[i]]] : 0;
      return occ_pixel;
    };
    say(std::string("scene ") + spec.name + " (" + spec.density + "): " + std::to_string(sc.size()) +
        " points, sweeping " +
        std::to_string(R.fixed_params.size() + R.depth_params.size() + R.density_params.size()) + " settings");
    {
      const Frame& f = render(Method::None, NAN);
      es.none_psnr = depth_psnr(f.depth, v.ref_depth, v.far);
      es.mesh_psnr_none = depth_psnr(f.depth, v.mesh, v.far);
      es.cls_none = classify(f.mask, truth_of_pixels());
    }
    for (double p : R.fixed_params) es.fixed_psnr.push_back(depth_psnr(render(Method::Fixed, p).depth, v.ref_depth, v.far));
    for (double p : R.depth_params) es.depth_psnr.push_back(depth_psnr(render(Method::Depth, p).depth, v.ref_depth, v.far));
    for (double p : R.density_params) es.density_psnr.push_back(depth_psnr(render(Method::Density, p).depth, v.ref_depth, v.far));
    es.fixed_peak = argmax(es.fixed_psnr);
    es.depth_peak = argmax(es.depth_psnr);
    es.density_peak = argmax(es.density_psnr);
    if (R.scenes.empty()) {  // A1 sets the normalization
      R.depth_p0 = R.depth_params[size_t(es.depth_peak)];
      R.density_p0 = R.density_params[size_t(es.density_peak)];
    }
    // Depth tuned for this scene, and density at the one fixed p'^.
    const Frame& fd = render(Method::Depth, R.depth_params[size_t(es.depth_peak)]);
    es.mesh_psnr_depth_best = depth_psnr(fd.depth, v.mesh, v.far);
    es.cls_depth_best = classify(fd.mask, truth_of_pixels());
    const Image<float> depth_best_d = fd.depth;
    const Image<Rgb8> depth_best_c = fd.color;
    const Frame& fn = render(Method::Density, opt.density_fixed * R.density_p0);
    es.density_fixed_psnr = depth_psnr(fn.depth, v.ref_depth, v.far);
    es.mesh_psnr_density_fixed = depth_psnr(fn.depth, v.mesh, v.far);
    es.cls_density_fixed = classify(fn.mask, truth_of_pixels());

    // Crop where the two differ most in depth: reference | depth | density.
    const int t = std::max(16, std::min(R.width, R.height) / 8);
    double best = -1;
    int bx = 0, by = 0;
    for (int y0 = 0; y0 + t <= R.height; y0 += t / 2)
      for (int x0 = 0; x0 + t <= R.width; x0 += t / 2) {
        double d = 0;
        for (int y = y0; y < y0 + t; ++y)
          for (int x = x0; x < x0 + t; ++x) d += std::abs(depth_best_d.at(x, y) - fn.depth.at(x, y));
        if (d > best) best = d, bx = x0, by = y0;
      }
    const int k = std::max(1, 256 / t);
    Image<Rgb8> strip(3 * (t * k + 4) - 4, t * k, Rgb8{255, 255, 255});
    paste(v.ref_color, bx, by, t, k, 0, strip);
    paste(depth_best_c, bx, by, t, k, 1, strip);
    paste(fn.color, bx, by, t, k, 2, strip);
    write_png(opt.out + "/crops/" + spec.name + ".png", strip);
    R.scenes.push_back(std::move(es));
  }

  // ---- frame times on A1, every method at its default, same run
  {
    say("timing " + std::to_string(frames) + " frames per method on A1");
    Renderer r(high);
    for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
      RenderOptions o;
      o.method = m;
      o.fill = fo;
      std::vector<double> ms;
      r.render(views[0].cam, o);  // warm up
      for (int i = 0; i < frames; ++i) {
        r.render(views[0].cam, o);
        ms.push_back(r.stats().ms_total);
      }
      std::sort(ms.begin(), ms.end());
      auto q = [&](double f) { return ms[std::min(ms.size() - 1, size_t(f * double(ms.size())))]; };
      R.timings.push_back({method_name(m), q(0.5), q(0.1), q(0.9)});
    }
  }

  // ---- eval.json
  nlohmann::json j;
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(v > 0 ? "inf" : "-inf"); };
  j["width"] = R.width;
  j["height"] = R.height;
  j["high_points"] = R.high_points;
  j["low_points"] = R.low_points;
  j["eps"] = opt.eps;
  j["density_fixed"] = opt.density_fixed;
  j["fixed_params"] = R.fixed_params;
  j["depth_params"] = R.depth_params;
  j["density_params"] = R.density_params;
  j["depth_p0"] = R.depth_p0;
  j["density_p0"] = R.density_p0;
  j["scenes"] = nlohmann::json::array();
  auto cls_json = [](const Classification& c) {
    return nlohmann::json{{"pixels", c.pixels}, {"occluded", c.occluded}, {"precision", c.precision()},
                          {"recall", c.recall()}, {"f1", c.f1()}, {"see_through", c.see_through()}};
  };
  for (const EvalScene& s : R.scenes) {
    nlohmann::json e;
    e["name"] = s.name;
    e["view"] = std::string(1, s.view);
    e["density"] = s.density;
    e["points"] = s.points;
    e["high_region_share"] = s.high_region_share;
    e["low_region_share"] = s.low_region_share;
    e["none_psnr"] = num(s.none_psnr);
    e["fixed_psnr"] = s.fixed_psnr;
    e["depth_psnr"] = s.depth_psnr;
    e["density_psnr"] = s.density_psnr;
    e["fixed_peak"] = R.fixed_params[size_t(s.fixed_peak)];
    e["depth_peak"] = R.depth_params[size_t(s.depth_peak)];
    e["density_peak"] = R.density_params[size_t(s.density_peak)];
    e["depth_best_psnr"] = s.depth_psnr[size_t(s.depth_peak)];
    e["density_fixed_psnr"] = s.density_fixed_psnr;
    e["mesh_psnr"] = {{"none", num(s.mesh_psnr_none)}, {"depth_best", num(s.mesh_psnr_depth_best)},
                      {"density_fixed", num(s.mesh_psnr_density_fixed)}};
    e["classification"] = {{"none", cls_json(s.cls_none)}, {"depth_best", cls_json(s.cls_depth_best)},
                           {"density_fixed", cls_json(s.cls_density_fixed)}};
    e["reference_self_psnr"] = num(s.reference_self_psnr);
    e["reference_occluded_kept"] = s.reference_occluded_kept;
    j["scenes"].push_back(e);
  }
  j["timings"] = nlohmann::json::array();
  for (const auto& t : R.timings)
    j["timings"].push_back({{"method", t.method}, {"median_ms", t.median_ms}, {"p10_ms", t.p10_ms}, {"p90_ms", t.p90_ms}});
  {
    std::ofstream f(opt.out + "/eval.json");
    f << j.dump(1) << "\n";
    if (!f) fail_output(opt.out + "/eval.json: write failed");
  }

  // ---- plots (optional)
  if (opt.plots) {
    const std::string tools = opt.tools_dir.empty() ? std::string(SSVIS_SOURCE_DIR) + "/tools" : opt.tools_dir;
    const std::string script = tools + "/plot_eval.py";
    const std::string py = find_python();
    if (!fs::exists(script)) {
      say("plots skipped: " + script + " not found");
    } else if (std::system((py + " -c 'import matplotlib' >/dev/null 2>&1").c_str()) != 0) {
      say("plots skipped: " + py + " has no matplotlib (apt-get install python3-matplotlib)");
    } else {
      say("plotting");
      const std::string cmd = py + " " + script + " " + opt.out + "/eval.json " + opt.out;
      R.plots_written = std::system(cmd.c_str()) == 0;
      if (!R.plots_written) say("plots failed: " + cmd);
    }
  }

  // ---- REPORT.md
  R.report_path = opt.out + "/REPORT.md";
  std::ofstream md(R.report_path);
  if (!md) fail_output(R.report_path + ": cannot create file");
  md << "# ssvis evaluation: occlusion rules against exact ground truth\n\n"
     << "Made by `ssvis eval" << (opt.quick ? " --quick" : "") << "` in "
     << fmt(total.ms() / 1000.0, 0) << " s. Built-in room (`make_indoor_scene`), scanned from three\n"
     << "stations: a dense cloud of " << R.high_points << " points and a sparse cloud of " << R.low_points
     << " points drawn from it at random;\nimages " << R.width << "x" << R.height
     << ". Method as in docs/evaluation.md.\n\n";
  md << "- **Truth**: a point is occluded when its depth exceeds the true surface depth along its own\n"
     << "  ray by more than " << opt.eps << " m (the room's boxes are its mesh).\n"
     << "- **Reference** per view: the dense cloud with the truly occluded points removed, filled by the\n"
     << "  same pull-push (every pixel filled, no background test, as in the paper).\n"
     << "- **PSNR** of a depth map: 10 log10(1 / mean(((d - d_ref) / far)^2)) over all pixels, with\n"
     << "  `far` the farthest true surface in the view (A: " << fmt(views[0].far) << " m, B: " << fmt(views[1].far) << " m).\n"
     << "- Density rule's front threshold: "
     << (opt.e_cells > 0 ? fmtg(opt.e_cells) + " cell widths at the cell's nearest depth (`--e-cells`)"
                         : "e = " + fmtg(opt.e) + " m (the paper's)")
     << ".\n"
     << "- Parameters are normalized by the peak on A1, as in the paper: p^ = p / " << fmtg(R.depth_p0)
     << " (depth), p'^ = p' / " << fmtg(R.density_p0) << " (density).\n\n";

  md << "## Scenes\n\n| scene | view | density | points | share kept, high region | share kept, low region |\n|---|---|---|---|---|---|\n";
  for (const EvalScene& s : R.scenes)
    md << "| " << s.name << " | " << s.view << " | " << s.density << " | " << s.points << " | "
       << fmt(s.high_region_share, 3) << " | " << fmt(s.low_region_share, 3) << " |\n";

  md << "\n## PSNR against the reference, by parameter (Fig. 4)\n\n";
  if (R.plots_written)
    md << "![PSNR curves](fig4_psnr_curves.png)\n\n![PSNR heat map](fig4_heatmap.png)\n\n";
  else
    md << "(Plots were not made: python3-matplotlib is missing. The numbers are below and in eval.json.)\n\n";
  auto sweep_table = [&](const char* title, const std::vector<double>& params, double p0,
                         std::vector<double> EvalScene::*field) {
    md << "**" << title << "** (dB; the peak in bold)\n\n| scene |";
    for (double p : params) md << " " << fmtg(p / p0) << " |";
    md << " peak |\n|---|";
    for (size_t i = 0; i < params.size(); ++i) md << "---|";
    md << "---|\n";
    for (const EvalScene& s : R.scenes) {
      const auto& v = s.*field;
      const int pk = argmax(v);
      md << "| " << s.name << " |";
      for (size_t i = 0; i < v.size(); ++i) md << (int(i) == pk ? " **" : " ") << fmt(v[i]) << (int(i) == pk ? "** |" : " |");
      md << " " << fmtg(params[size_t(pk)] / p0) << " |\n";
    }
    md << "\n";
  };
  sweep_table("depth rule, p^ = p / p0", R.depth_params, R.depth_p0, &EvalScene::depth_psnr);
  sweep_table("density rule, p'^ = p' / p'0", R.density_params, R.density_p0, &EvalScene::density_psnr);
  sweep_table("fixed level (not normalized)", R.fixed_params, 1.0, &EvalScene::fixed_psnr);

  // Peaks and their spread.
  double dmin = 1e9, dmax = 0, nmin = 1e9, nmax = 0;
  for (const EvalScene& s : R.scenes) {
    const double dp = R.depth_params[size_t(s.depth_peak)] / R.depth_p0, np = R.density_params[size_t(s.density_peak)] / R.density_p0;
    dmin = std::min(dmin, dp), dmax = std::max(dmax, dp), nmin = std::min(nmin, np), nmax = std::max(nmax, np);
  }
  md << "Peak spread over the ten scenes: depth p^ from " << fmtg(dmin) << " to " << fmtg(dmax) << " (a factor of "
     << fmtg(dmax / dmin) << "); density p'^ from " << fmtg(nmin) << " to " << fmtg(nmax) << " (a factor of "
     << fmtg(nmax / nmin) << ").\n\n";
  // The same within each view: density changes only, the view held.
  std::string per_view;
  for (char view : {'A', 'B'}) {
    double a = 1e9, b = 0, c = 1e9, d = 0;
    for (const EvalScene& s : R.scenes) {
      if (s.view != view) continue;
      const double dp = R.depth_params[size_t(s.depth_peak)] / R.depth_p0, np = R.density_params[size_t(s.density_peak)] / R.density_p0;
      a = std::min(a, dp), b = std::max(b, dp), c = std::min(c, np), d = std::max(d, np);
    }
    per_view += std::string(per_view.empty() ? "" : "; ") + "view " + view + ": depth " + fmtg(a) + " to " + fmtg(b) +
                " (x" + fmtg(b / a) + "), density " + fmtg(c) + " to " + fmtg(d) + " (x" + fmtg(d / c) + ")";
  }
  md << "Within one view, where only the density changes: " << per_view << ".\n\n";

  md << "## Density at one fixed p'^ = " << opt.density_fixed << " against depth tuned per scene (Fig. 5)\n\n";
  if (R.plots_written) md << "![comparison](fig5_comparison.png)\n\n";
  md << "| scene | density, p'^ = " << opt.density_fixed << " (dB) | depth at its peak (dB) | depth - density | class |\n|---|---|---|---|---|\n";
  int better = 0, same = 0, worse = 0;
  std::vector<std::string> worse_names, better_names;
  for (const EvalScene& s : R.scenes) {
    const double d = s.depth_psnr[size_t(s.depth_peak)] - s.density_fixed_psnr;
    const char* cls = d > 0.2 ? "depth better" : d < -0.2 ? "density better" : "same (within 0.2 dB)";
    if (d > 0.2) ++worse, worse_names.push_back(s.name);
    else if (d < -0.2) ++better, better_names.push_back(s.name);
    else ++same;
    md << "| " << s.name << " | " << fmt(s.density_fixed_psnr) << " | " << fmt(s.depth_psnr[size_t(s.depth_peak)]) << " | "
       << fmt(d) << " | " << cls << " |\n";
  }
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
    return s.empty() ? std::string("none") : s;
  };
  md << "\nWith p'^ fixed, density beats the tuned depth rule by more than 0.2 dB in " << better << " scene(s) ("
     << join(better_names) << "), is within 0.2 dB in " << same << ", and loses by more than 0.2 dB in " << worse
     << " (" << join(worse_names) << ").\n\n";

  md << "## Renders where the two differ most (Fig. 6)\n\nEach strip: reference | depth at its peak | density at p'^ = "
     << opt.density_fixed << ", the tile where their depths differ most.\n\n";
  for (const EvalScene& s : R.scenes) md << "**" << s.name << "**\n\n![" << s.name << "](crops/" << s.name << ".png)\n\n";

  md << "## Removal against the truth\n\nPer pixel holding a point; positive = truly occluded. See-through = truly occluded points left visible.\n\n"
     << "| scene | method | precision | recall | F1 | see-through | PSNR vs mesh (dB) |\n|---|---|---|---|---|---|---|\n";
  for (const EvalScene& s : R.scenes) {
    auto row = [&](const char* m, const Classification& c, double mesh) {
      md << "| " << s.name << " | " << m << " | " << fmt(c.precision(), 3) << " | " << fmt(c.recall(), 3) << " | "
         << fmt(c.f1(), 3) << " | " << fmt(100 * c.see_through(), 1) << "% | " << fmt(mesh) << " |\n";
    };
    row("none", s.cls_none, s.mesh_psnr_none);
    row("depth (peak)", s.cls_depth_best, s.mesh_psnr_depth_best);
    row("density (p'^ fixed)", s.cls_density_fixed, s.mesh_psnr_density_fixed);
  }

  md << "\n## Frame time on A1, " << R.width << "x" << R.height << ", " << R.high_points << " points (CPU, "
     << thread_count() << " threads, " << frames << " frames, defaults)\n\n| method | median ms | p10 | p90 | FPS |\n|---|---|---|---|---|\n";
  for (const auto& t : R.timings)
    md << "| " << t.method << " | " << fmt(t.median_ms, 1) << " | " << fmt(t.p10_ms, 1) << " | " << fmt(t.p90_ms, 1) << " | "
       << fmt(1000.0 / t.median_ms, 1) << " |\n";
  const double t_depth = R.timings[2].median_ms, t_density = R.timings[3].median_ms;

  // Findings, from the numbers above.
  double none_st = 0, dens_st = 0;
  for (const EvalScene& s : R.scenes) none_st += s.cls_none.see_through(), dens_st += s.cls_density_fixed.see_through();
  none_st /= double(R.scenes.size()), dens_st /= double(R.scenes.size());
  const EvalScene* worst = &R.scenes[0];
  for (const EvalScene& s : R.scenes)
    if (s.depth_psnr[size_t(s.depth_peak)] - s.density_fixed_psnr >
        worst->depth_psnr[size_t(worst->depth_peak)] - worst->density_fixed_psnr)
      worst = &s;
  md << "\n## Findings\n\n"
     << "- **Peaks.** The depth rule's best p moves by a factor of " << fmtg(dmax / dmin)
     << " across the scenes; the density rule's best p' by a factor of " << fmtg(nmax / nmin) << " (" << per_view << "). "
     << (nmax / nmin < dmax / dmin ? "The density rule needs less re-tuning when the density changes, as the paper claims."
                                    : "On this run the density rule's peak moves as much as the depth rule's: the paper's claim does not hold here.")
     << "\n"
     << "- **One parameter.** With p'^ = " << opt.density_fixed << " fixed, the density rule is at least as good as the "
     << "depth rule tuned per scene (within 0.2 dB or better) in " << better + same << " of " << R.scenes.size()
     << " scenes.\n"
     << "- **Where density still loses.** The largest loss is " << worst->name << " ("
     << fmt(worst->depth_psnr[size_t(worst->depth_peak)] - worst->density_fixed_psnr) << " dB behind tuned depth; "
     << worst->density << "); see its crop above.\n"
     << "- **See-through.** Without occlusion estimation every truly occluded point that wins a pixel stays visible ("
     << fmt(100 * none_st, 1) << "% on average); the density rule leaves " << fmt(100 * dens_st, 1) << "%.\n"
     << "- **Cost.** On A1 the density rule takes " << fmt(t_density, 1) << " ms a frame against " << fmt(t_depth, 1)
     << " ms for the depth rule (ratio " << fmt(t_density / t_depth, 2) << "; the paper paid 1.12).\n";
  md.close();
  if (!md) fail_output(R.report_path + ": write failed");
  say("wrote " + R.report_path + " in " + fmt(total.ms() / 1000.0, 0) + " s");
  return R;
}

}  // namespace ssvis
