// The ssvis renderer: the whole pipeline in one call, with options and stats.
//
//   Renderer r(cloud);                 // prepares per-cloud data once
//   const Frame& f = r.render(camera, options);
//   r.stats().ms_total ...
//
// Buffers live in the Renderer and are reused across frames and views.
#pragma once
#include <array>
#include <limits>
#include <memory>
#include <string>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/image.hpp"
#include "ssvis/stages.hpp"

namespace ssvis {

// The rule that sizes the occlusion neighbourhood.
enum class Method {
  None,     // no occlusion estimation: one-pixel points plus fill
  Fixed,    // one level for the whole image (Pintus et al. 2011); param = level
  Depth,    // L = p / z (Bouchiba et al. 2018); param = p, pixels x scene units
  Density,  // L = p' / sqrt(sigma) (Morishima & Ogawa); param = p', dimensionless
};

const char* method_name(Method m);
// Parses "none", "fixed", "depth", "density"; throws Error(Usage).
Method parse_method(const std::string& name);

// The default parameter of a method (the fixed level, p or p'); NaN for None.
double default_param(Method m);

// How the final color is made.
enum class ShadeMode {
  Auto,       // point colors, else intensity as gray, else eye-dome lighting
  Color,      // point colors (Error(Usage) at render when the cloud has none)
  Intensity,  // intensity as gray (Error(Usage) when the cloud has none)
  Edl,        // eye-dome lighting over the albedo that Auto would choose
};

struct RenderOptions {
  Method method = Method::Density;
  double param = std::numeric_limits<double>::quiet_NaN();  // NaN: default_param(method)
  double threshold = kDefaultThreshold; // 0 .. 1
  double e = kDefaultFrontE;            // density rule's front threshold, scene units
  double e_cells = kDefaultFrontECells; // > 0: threshold in cell widths at zmin; 0: use e
  int density_cell = 16;                // density grid cell, pixels
  bool median = true;                   // density rule's 3x3 median
  int max_level = 7;                    // largest neighbourhood level (3 * 2^7 = 384 px)
  FillOptions fill;
  ShadeMode shade = ShadeMode::Auto;
  ShadeOptions shading;                 // edl flag is set from `shade`
  // Keep each pixel's winning point (its index in the cloud) for
  // read_winners(). Without it both backends carry the winners' colors (or
  // intensities) through the projection instead, when those are the albedo
  // (Payload::Color, Payload::Intensity; the fill's gather of them saved:
  // about 1.2 ms a frame at 1024x1024), and then at exactly equal depths the
  // point with the lower color word (or intensity bits) wins a pixel, where
  // with it the lower index does.
  bool winners = false;
};

// Throws Error(Usage) naming the option when a value is out of range.
void validate(const RenderOptions& options);

struct RenderStats {
  // resolved options
  Method method = Method::Density;
  double param = 0;  // the value the rule used; NaN for None
  double threshold = 0;
  double e = 0;
  // counts
  ProjectStats project;
  size_t removed = 0;  // points removed as occluded
  size_t kept = 0;
  // milliseconds per stage
  double ms_project = 0, ms_pyramid = 0, ms_levels = 0, ms_occlusion = 0, ms_fill = 0,
         ms_shade = 0, ms_total = 0;
  // The CPU without eye-dome lighting shades each row as it fills it
  // (fill_and_shade): ms_fill is both stages then, and ms_shade 0.
  bool shaded_in_fill = false;
  // The frame has the filled depth (Frame::depth): RenderOptions::fill.depth,
  // or eye-dome lighting, which reads it.
  bool filled_depth = true;
};

struct Frame {
  Image<Rgb8> color;        // final image
  Image<float> depth;       // final filled depth, view-space z; 0 where unfilled;
                            // empty without RenderOptions::fill.depth (unless eye-dome lighting)
  Image<float> point_depth; // depth of the projected points before removal; 0 where none
  Image<uint8_t> mask;      // MaskCode per pixel
};

// Where the pipeline runs.
enum class Backend {
  Cpu,  // the stages in src/cpu/, OpenMP threads
  Gl,   // OpenGL 4.5 compute shaders (gl.hpp), headless through EGL
};
const char* backend_name(Backend b);
// Parses "cpu", "gl"; throws Error(Usage).
Backend parse_backend(const std::string& name);

// What both backends share: one view in, one frame and its stats out.
class FrameRenderer {
 public:
  virtual ~FrameRenderer() = default;
  // Renders one view. The returned frame stays valid until the next call.
  // Throws Error(Usage) for invalid options or camera.
  virtual const Frame& render(const Camera& camera, const RenderOptions& options) = 0;
  // Runs the pipeline and fills stats() without reading the frame back
  // (what a benchmark or an on-screen viewer needs); the CPU backend
  // renders.
  virtual void draw(const Camera& camera, const RenderOptions& options) = 0;
  virtual const RenderStats& stats() const = 0;
  // Each pixel's winning point of the last frame (its index in the cloud,
  // kNoPoint where none): what scoring against a ground truth needs. The
  // CPU backend keeps them only for a frame rendered with
  // RenderOptions::winners (Error(Usage) otherwise); the GL backend always.
  virtual void read_winners(Image<uint32_t>& out) const = 0;
  virtual Backend backend() const = 0;
  // A line naming what renders (e.g. "cpu, 2 threads", "gl: llvmpipe ...").
  virtual std::string describe() const = 0;
};

// A renderer on `backend` for `cloud`, which must outlive it. Throws
// Error(Device) when the backend cannot start (the GL backend says which
// platforms it tried and why each failed).
std::unique_ptr<FrameRenderer> make_renderer(const PointCloud& cloud, Backend backend);
// Throws what make_renderer would when `backend` cannot start here, without
// a cloud: for commands that check before a long load.
void check_backend(Backend backend);

// Shared by the backends: the albedo and lighting `mode` asks for on
// `cloud` (Error(Usage) when the cloud lacks what it names) ...
struct ShadingChoice {
  AlbedoSource source = AlbedoSource::Gray;
  bool edl = true;
};
ShadingChoice choose_shading(const PointCloud& cloud, ShadeMode mode);
// ... what the projection's keys carry: the winners' colors or intensities
// where those are the albedo and the winners are not asked for
// (RenderOptions::winners), else their indices ...
Payload frame_payload(const RenderOptions& options, AlbedoSource source);
// ... read_winners' check: Error(Usage) unless the frame's keys carried the
// indices ...
void check_winners_kept(Payload payload);
// ... the parameter the rule uses (NaN for None) ...
double resolved_param(const RenderOptions& options);
// ... the stats a frame starts from (resolved options, zero counts) ...
RenderStats initial_stats(const RenderOptions& options);
// ... the camera and cloud checks (Error(Usage)) ...
void validate_camera(const Camera& camera);
void validate_cloud(const PointCloud& cloud);
// ... and the gray range of the intensity: its 1st and 99th percentile on an
// even sample of at most 65536 points ({0, 1} without intensity).
std::array<float, 2> intensity_range(const PointCloud& cloud);

class Renderer final : public FrameRenderer {
 public:
  // Keeps a reference to `cloud`, which must outlive the renderer.
  explicit Renderer(const PointCloud& cloud);

  const Frame& render(const Camera& camera, const RenderOptions& options) override;
  void draw(const Camera& camera, const RenderOptions& options) override { render(camera, options); }
  const RenderStats& stats() const override { return stats_; }
  // Error(Usage) when the last frame did not keep them (RenderOptions::winners).
  void read_winners(Image<uint32_t>& out) const override;
  Backend backend() const override { return Backend::Cpu; }
  std::string describe() const override;
  // Asks the kernel to back the cloud's points (positions, colors,
  // intensities) with 2 MiB pages now, as the frame buffers are from their
  // allocation: every frame streams them, and with 4 KiB pages the
  // projection took about 3% longer (docs/performance.md, eighteenth
  // round). For a long session only: on the 2-core VM the move took 0.30-
  // 0.38 s for 10M colored points, which the 0.1 ms a frame it saves there
  // pays back after about 3000 frames. Advice only (Linux 6.1 on, with
  // transparent huge pages not off): false where the kernel refused some
  // part; the points' values never change.
  bool use_huge_pages();
  // Bytes the renderer holds for its frames (every buffer's capacity): the
  // frame state the memory target is about (the cloud itself not counted).
  size_t memory_bytes() const;
  // Intermediate results of the last render, for tests and debugging. The
  // point depth, the mask codes and the filled depth are moved into the
  // frame (points().depth, occlusion().code and filled().depth are empty
  // after a render: read frame.point_depth, frame.mask, frame.depth). The
  // filled weight and color are kept only with eye-dome lighting (without
  // it each row is shaded as it is filled: fill_and_shade); fill() on the
  // point image, the mask and albedo() gives them. The rules'
  // levels() are in their per-cell form (per_pixel_levels() expands them).
  const PointImage& points() const { return points_; }
  const DepthPyramid& pyramid() const { return pyramid_; }
  const LevelMap& levels() const { return levels_; }
  const DensityGrid& density_grid() const { return grid_; }
  const OcclusionMask& occlusion() const { return mask_; }
  // (empty after a frame whose point image held the colors: Payload::Color)
  const PixelAlbedo& albedo() const { return albedo_; }
  const FilledImage& filled() const { return filled_; }

 private:
  const PointCloud& cloud_;
  PointBatches batches_;
  float intensity_min_ = 0, intensity_max_ = 1;
  PointImage points_;
  DepthPyramid pyramid_;
  LevelMap levels_;
  DensityGrid grid_;
  OcclusionMask mask_;
  PixelAlbedo albedo_;
  FillScratch fill_scratch_;
  FilledImage filled_;
  Image<float> log_depth_;
  Frame frame_;
  RenderStats stats_;
};

// Number of threads the stages use (0: all cores). Results do not depend on it.
void set_thread_count(int threads);
int thread_count();

}  // namespace ssvis
