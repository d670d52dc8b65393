// The ssvis pipeline in one place: project -> pyramid -> level map ->
// occlusion -> fill -> shade. One call and one timer per stage.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "ssvis/timer.hpp"
#include "ssvis/error.hpp"
#include "ssvis/render.hpp"

namespace ssvis {

const char* method_name(Method m) {
  switch (m) {
    case Method::None: return "none";
    case Method::Fixed: return "fixed";
    case Method::Depth: return "depth";
    case Method::Density: return "density";
  }
  return "?";
}

Method parse_method(const std::string& s) {
  if (s == "none") return Method::None;
  if (s == "fixed") return Method::Fixed;
  if (s == "depth") return Method::Depth;
  if (s == "density") return Method::Density;
  fail_usage("unknown method '" + s + "' (expected none, fixed, depth or density)");
}

double default_param(Method m) {
  switch (m) {
    case Method::None: return std::numeric_limits<double>::quiet_NaN();
    case Method::Fixed: return kDefaultFixedLevel;
    case Method::Depth: return kDefaultDepthP;
    case Method::Density: return kDefaultDensityP;
  }
  return 0;
}

void validate(const RenderOptions& o) {
  auto bad = [](const std::string& what) { fail_usage(what); };
  if (o.method == Method::Fixed && !std::isnan(o.param) &&
      !(o.param >= 0 && o.param <= o.max_level && o.param == std::floor(o.param)))
    bad("--param for the fixed method is a level, a whole number in 0.." +
        std::to_string(o.max_level));
  if ((o.method == Method::Depth || o.method == Method::Density) &&
      !std::isnan(o.param) && !(o.param > 0 && std::isfinite(o.param)))
    bad("--param must be a positive number");
  if (!(o.threshold >= 0 && o.threshold <= 2)) bad("--threshold must be in 0..2");
  if (!(o.e > 0 && std::isfinite(o.e))) bad("--e must be a positive number (scene units)");
  if (!(o.e_cells >= 0 && std::isfinite(o.e_cells))) bad("--e-cells must be 0 or a positive number");
  if (o.density_cell < 1 || o.density_cell > 256) bad("--cell must be in 1..256 pixels");
  if (o.max_level < 0 || o.max_level > 12) bad("--max-level must be in 0..12");
  if (o.fill.levels < 0 || o.fill.levels > 16) bad("--fill-levels must be in 0..16");
  if (o.fill.background_sectors < 0 || o.fill.background_sectors > 8)
    bad("--fill-background must be in 0..8");
  if (o.fill.background_levels < 0 || o.fill.background_levels > 16)
    bad("the background test's levels must be in 0..16");
  if (o.shading.edl_radius < 1 || o.shading.edl_radius > 8) bad("--edl-radius must be in 1..8");
  if (!(o.shading.edl_strength >= 0 && std::isfinite(o.shading.edl_strength)))
    bad("--edl-strength must be a non-negative number");
}

void set_thread_count(int threads) {
  omp_set_num_threads(threads > 0 ? threads : omp_get_num_procs());
}
int thread_count() { return omp_get_max_threads(); }

const char* backend_name(Backend b) { return b == Backend::Gl ? "gl" : "cpu"; }

Backend parse_backend(const std::string& s) {
  if (s == "cpu") return Backend::Cpu;
  if (s == "gl") return Backend::Gl;
  fail_usage("unknown backend '" + s + "' (expected cpu or gl)");
}

Payload frame_payload(const RenderOptions& o, AlbedoSource source) {
  if (o.winners) return Payload::Index;
  switch (source) {
    case AlbedoSource::Color: return Payload::Color;
    case AlbedoSource::Intensity: return Payload::Intensity;
    case AlbedoSource::Gray: break;
  }
  return Payload::Index;
}

void check_winners_kept(Payload payload) {
  if (payload != Payload::Index)
    fail_usage(std::string("read_winners: the last frame kept its points' ") +
               (payload == Payload::Color ? "colors" : "intensities") +
               ", not its winners; render with RenderOptions::winners");
}

ShadingChoice choose_shading(const PointCloud& cloud, ShadeMode mode) {
  ShadingChoice c;
  c.source = cloud.has_color()       ? AlbedoSource::Color
             : cloud.has_intensity() ? AlbedoSource::Intensity
                                     : AlbedoSource::Gray;
  c.edl = c.source == AlbedoSource::Gray;
  switch (mode) {
    case ShadeMode::Auto: break;
    case ShadeMode::Color:
      if (!cloud.has_color()) fail_usage("--shade color: the cloud has no colors");
      c.source = AlbedoSource::Color, c.edl = false;
      break;
    case ShadeMode::Intensity:
      if (!cloud.has_intensity()) fail_usage("--shade intensity: the cloud has no intensity");
      c.source = AlbedoSource::Intensity, c.edl = false;
      break;
    case ShadeMode::Edl: c.edl = true; break;
  }
  return c;
}

double resolved_param(const RenderOptions& o) {
  return o.method == Method::None ? std::numeric_limits<double>::quiet_NaN()
         : std::isnan(o.param)    ? default_param(o.method)
                                  : o.param;
}

RenderStats initial_stats(const RenderOptions& o) {
  RenderStats st;
  st.method = o.method;
  st.param = resolved_param(o);
  st.threshold = o.threshold;
  st.e = o.e;
  return st;
}

void validate_camera(const Camera& camera) {
  if (camera.width < 1 || camera.height < 1 || camera.width > 16384 || camera.height > 16384)
    fail_usage("camera size must be in 1x1 .. 16384x16384");
  if (!(camera.near >= 0) || !std::isfinite(camera.near))
    fail_usage("camera near plane must be a finite depth of 0 or more, not " + std::to_string(camera.near));
}

std::array<float, 2> intensity_range(const PointCloud& cloud) {
  if (!cloud.has_intensity() || cloud.size() == 0) return {0.0f, 1.0f};
  // Gray from the 1st to the 99th percentile, so a few outliers do not
  // darken the image.
  const size_t n = cloud.size(), step = std::max<size_t>(1, n / 65536);
  std::vector<float> v;
  for (size_t i = 0; i < n; i += step) v.push_back(cloud.intensity[i]);
  const size_t lo = v.size() / 100, hi = v.size() - 1 - v.size() / 100;
  std::nth_element(v.begin(), v.begin() + long(lo), v.end());
  const float a = v[lo];
  std::nth_element(v.begin(), v.begin() + long(hi), v.end());
  return {a, v[hi]};
}

void validate_cloud(const PointCloud& cloud) {
  if (cloud.size() >= kNoPoint)
    fail_usage("the cloud has " + std::to_string(cloud.size()) +
               " points; ssvis renders at most 4294967294");
}

Renderer::Renderer(const PointCloud& cloud) : cloud_(cloud) {
  validate_cloud(cloud);
  batches_ = make_batches(cloud);
  const std::array<float, 2> r = intensity_range(cloud);
  intensity_min_ = r[0], intensity_max_ = r[1];
}

namespace {

template <class T, class A>
size_t bytes(const std::vector<T, A>& v) {
  return v.capacity() * sizeof(T);
}
template <class T>
size_t bytes(const Image<T>& i) {
  return bytes(i.data);
}
template <class T>
size_t bytes(const std::vector<Image<T>>& levels) {
  size_t n = 0;
  for (const Image<T>& i : levels) n += bytes(i);
  return n;
}

}  // namespace

bool Renderer::use_huge_pages() {
  auto advise = [](const auto& v) { return v.empty() || advise_huge_pages(v.data(), v.size() * sizeof(v[0])); };
  const bool positions = advise(cloud_.positions), colors = advise(cloud_.colors), intensity = advise(cloud_.intensity);
  return positions && colors && intensity;
}

size_t Renderer::memory_bytes() const {
  const FillScratch& f = fill_scratch_;
  return bytes(batches_.bounds) + bytes(batches_.finite) + bytes(batches_.fine_bounds) +
         bytes(batches_.fine_finite) + bytes(batches_.group_bounds) + bytes(batches_.group_finite) + bytes(points_.key) + bytes(points_.depth) + bytes(points_.index) +
         bytes(points_.units) + bytes(points_.unit_slots) + bytes(points_.fine_rows) +
         bytes(points_.row_points) + bytes(points_.row_cost) + bytes(points_.band_rows) +
         bytes(points_.band_rate) + bytes(points_.row_units) +
         bytes(pyramid_.z) + bytes(pyramid_.src) + bytes(pyramid_.point_x) + bytes(pyramid_.point_y) +
         bytes(pyramid_.reached_before) +
         bytes(levels_.level) + bytes(levels_.cells) + bytes(mask_.row_levels) + bytes(grid_.zmin) + bytes(grid_.front_count) + bytes(grid_.sigma) +
         bytes(grid_.raw_level) + bytes(grid_.cell_level) + bytes(mask_.code) + bytes(albedo_.word) + bytes(f.w) +
         bytes(f.v) + bytes(f.occupied) + bytes(f.neighbours) + bytes(f.background) + bytes(f.near1) +
         bytes(f.open_rows) + bytes(f.read) + bytes(f.read_blocks) +
         bytes(f.rows_weight) + bytes(f.rows_color) +
         bytes(filled_.depth) + bytes(filled_.weight) + bytes(filled_.color) + bytes(log_depth_) +
         bytes(frame_.color) + bytes(frame_.depth) + bytes(frame_.point_depth) + bytes(frame_.mask);
}

void Renderer::read_winners(Image<uint32_t>& out) const {
  check_winners_kept(points_.payload);
  out = points_.index;
}

std::string Renderer::describe() const {
  const int t = thread_count();
  return "cpu, " + std::to_string(t) + (t == 1 ? " thread" : " threads") +
         ", " + simd_name();
}

const Frame& Renderer::render(const Camera& camera, const RenderOptions& o) {
  validate(o);
  validate_camera(camera);
  const ShadingChoice shading = choose_shading(cloud_, o.shade);
  const AlbedoSource source = shading.source;
  const bool edl = shading.edl;

  // The frame's depth, point depth and mask are stage outputs moved out at
  // the end of the last render: take their storage back (no copies, no
  // allocation once the size is stable).
  std::swap(points_.depth, frame_.point_depth);
  std::swap(mask_.code, frame_.mask);
  std::swap(filled_.depth, frame_.depth);

  RenderStats& st = stats_;
  st = initial_stats(o);
  Timer total;

  // 1. Project: one pixel per point, nearest wins.
  Timer t;
  // The keys carry the winners' colors or intensities where those are the
  // albedo, unless the winners themselves are asked for.
  const Payload payload = frame_payload(o, source);
  project(cloud_, camera, points_, &st.project, &batches_, payload);
  st.ms_project = t.ms();

  if (o.method == Method::None) {
    // Stages 2-4 skipped: every projected point is kept.
    t = Timer();
    keep_all(points_, mask_);
    st.ms_occlusion = t.ms();
  } else {
    // 2. Min-depth pyramid, deep enough for the largest neighbourhood and
    //    for the depth rule's 8x8 smoothing.
    t = Timer();
    build_depth_pyramid(points_, camera, std::max(o.max_level, 3) + 1, pyramid_);
    st.ms_pyramid = t.ms();

    // 3. Neighbourhood level map, by the chosen rule.
    t = Timer();
    switch (o.method) {
      case Method::Fixed: level_map_fixed(points_, int(st.param), levels_); break;
      case Method::Depth: level_map_depth(points_, pyramid_, st.param, o.max_level, levels_); break;
      case Method::Density: {
        DensityOptions d;
        d.p = st.param;
        d.e = o.e;
        d.e_cells = o.e_cells;
        d.focal = camera.fx;
        d.cell = o.density_cell;
        d.median = o.median;
        d.max_level = o.max_level;
        d.per_pixel = false;  // the occlusion test reads the cells' levels
        level_map_density(pyramid_, d, grid_, levels_);
        break;
      }
      case Method::None: break;
    }
    st.ms_levels = t.ms();

    // 4. Occlusion: the 8-sector test at each pixel's level; removal is the
    //    mask itself (removed pixels are no fill sources).
    t = Timer();
    estimate_occlusion(pyramid_, levels_, o.threshold, mask_);
    st.ms_occlusion = t.ms();
  }
  st.removed = mask_.removed;
  st.kept = mask_.kept;

  // 5. Fill: pull-push of depth and albedo from the kept points.
  // 6. Shade: without eye-dome lighting, each row as soon as it is filled.
  t = Timer();
  // With colors in the keys, the point image's words are the albedo: lent
  // to the fill (which reads only the point image's depths), not copied.
  const bool lent = payload == Payload::Color;
  if (lent) {
    albedo_.source = AlbedoSource::Color;
    std::swap(albedo_.word, points_.index);
  } else {
    pixel_albedo(cloud_, points_, source, intensity_min_, intensity_max_, albedo_);
  }
  ShadeOptions so = o.shading;
  so.edl = edl;
  // The lighting reads the filled depths: with it they are written anyway.
  FillOptions fo = o.fill;
  fo.depth = o.fill.depth || edl;
  // Eye-dome lighting reads the filled depths around each pixel: there the
  // shading is a pass of its own (below), timed as such.
  // The kept pixels' depths from the pyramid's level 0 where there is one
  // (the occlusion test has just read it), else from the point image.
  auto fill_from = [&](const auto& depths) {
    if (edl)
      fill(depths, mask_, albedo_, fo, fill_scratch_, filled_);
    else
      fill_and_shade(depths, mask_, albedo_, fo, so, fill_scratch_, log_depth_, filled_, frame_.color);
  };
  if (o.method == Method::None)
    fill_from(points_);
  else
    fill_from(pyramid_);
  if (lent) std::swap(albedo_.word, points_.index);
  st.ms_fill = t.ms();
  if (edl) {
    t = Timer();
    shade(filled_, so, log_depth_, frame_.color);
    st.ms_shade = t.ms();
  }
  st.shaded_in_fill = !edl;
  st.filled_depth = fo.depth;

  // Move the results the frame reports into it.
  std::swap(points_.depth, frame_.point_depth);
  std::swap(mask_.code, frame_.mask);
  std::swap(filled_.depth, frame_.depth);
  st.ms_total = total.ms();
  return frame_;
}

}  // namespace ssvis
