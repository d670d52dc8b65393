// The GL backend: the ssvis pipeline as OpenGL 4.5 compute shaders
// (shaders/), in a headless EGL context, with the same options and outputs
// as the CPU Renderer (render.hpp). Integer results (projection winners,
// levels, masks) equal the CPU's; floats agree to a few ulps on drivers with
// IEEE arithmetic (llvmpipe) and the eye-dome factor to the precision of the
// driver's exp and log2.
//
//   GlRenderer r(cloud);          // context, programs, cloud upload: once
//   const Frame& f = r.render(camera, options);
//
// Buffers are created on the first frame of a size and reused after.
#pragma once
#include <memory>
#include <string>

#include "ssvis/bench.hpp"
#include "ssvis/render.hpp"

namespace ssvis {

struct GlOptions {
  // Points per upload chunk (one storage buffer and one dispatch each);
  // 0: as many as the driver's limits allow, at most 4M. Rounded to a
  // multiple of 4096. Results do not depend on it.
  size_t chunk_points = 0;
  // true: a headless EGL context of its own. false: the OpenGL 4.5 context
  // current on the calling thread (a viewer's window), which must stay
  // current whenever the renderer is used.
  bool own_context = true;
};

class GlRenderer final : public FrameRenderer {
 public:
  // Makes the context and uploads the cloud. Throws Error(Device) when no
  // OpenGL 4.5 context can be made (naming each platform tried) or the
  // cloud or image exceeds the device's limits.
  explicit GlRenderer(const PointCloud& cloud, const GlOptions& options = {});
  ~GlRenderer() override;

  const Frame& render(const Camera& camera, const RenderOptions& options) override;
  void draw(const Camera& camera, const RenderOptions& options) override;
  const RenderStats& stats() const override;
  void read_winners(Image<uint32_t>& out) const override;
  Backend backend() const override { return Backend::Gl; }
  std::string describe() const override;
  // True when stage times come from GL_TIME_ELAPSED queries; false when the
  // driver reports 0 for them (llvmpipe) and they are glFinish-bracketed
  // wall times.
  bool gpu_timers() const;
  // The storage buffer holding the last frame's colors, one RGBA8 word per
  // pixel (red in the low byte), row 0 at the top: what a viewer draws
  // from without reading the frame back.
  unsigned color_buffer() const;

  // The bench's floors on the device: stream the uploaded positions once,
  // and write then read 64 bytes per pixel of a w x h frame (as the CPU's
  // measure_floors), each the best of 5 (ssvis bench calls it before and
  // after the frames and keeps the better of the two).
  BenchFloors measure_floors(int width, int height);

  // The last frame's intermediate results, read back (for tests; slow).
  void read_points(PointImage& out) const;       // depth and index (no keys; out.payload says what index holds)
  void read_pyramid(DepthPyramid& out) const;
  void read_levels(LevelMap& out) const;
  void read_density_grid(DensityGrid& out) const;  // density rule only
  void read_mask(OcclusionMask& out) const;
  void read_filled(FilledImage& out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ssvis
