// The GL backend's pipeline in one place: project -> pyramid -> level map ->
// occlusion -> fill -> shade, as compute passes (shaders/, one file per
// pass) over storage buffers that live in the renderer and are reused across
// frames. Every pass mirrors its CPU stage (src/cpu/) operation for
// operation; the binding points and uniform locations come from
// shaders/layout.h, shared with the shaders.
#include "ssvis/gl.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <optional>

#include "../shaders/layout.h"
#include "gl/gl.hpp"
#include "ssvis/error.hpp"
#include "ssvis/timer.hpp"

namespace ssvis {
namespace {

// A density cell as the shaders hold it (struct Cell in the density passes).
struct GlCell {
  float zmin;
  uint32_t front_count;
  float sigma;
  int32_t raw_level;
  int32_t cell_level;
};
static_assert(sizeof(GlCell) == 20, "std430 layout of Cell");
static_assert(sizeof(Vec3f) == 12, "positions upload as float[3 n]");

enum Stage { kProject, kPyramid, kLevels, kOcclusion, kFill, kShade, kStages };

struct Size {
  int w = 0, h = 0;
};

std::string hex(GLenum e) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%04x", unsigned(e));
  return b;
}

// Level k of a pyramid over w x h: ceil(w / 2^k) x ceil(h / 2^k), as on the CPU.
Size half(Size s) { return {(s.w + 1) / 2, (s.h + 1) / 2}; }

// The context: its own headless one, or the caller's current one (checked).
std::unique_ptr<gl::Context> open_context(bool own) {
  if (own) return std::make_unique<gl::Context>();
  if (!glGetString(GL_VERSION))
    fail_device("GlOptions::own_context is false but no OpenGL context is current");
  GLint major = 0, minor = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  if (major * 10 + minor < 45)
    fail_device("the current OpenGL context is " + std::to_string(major) + "." +
                std::to_string(minor) + "; the GL backend needs 4.5");
  return nullptr;
}

// A buffer of one uint per pixel (the shaders' levels and mask codes) read
// back into a w x h image of bytes.
void download_bytes(const gl::Buffer& b, int w, int h, Image<uint8_t>& out) {
  std::vector<uint32_t> u(size_t(w) * size_t(h));
  b.download(u.data(), u.size() * 4);
  out.reshape(w, h);
  for (size_t i = 0; i < u.size(); ++i) out.data[i] = uint8_t(u[i]);
}

}  // namespace

struct GlRenderer::Impl {
  Impl(const PointCloud& c, bool own) : cloud(c), context(open_context(own)) {}

  const PointCloud& cloud;
  std::unique_ptr<gl::Context> context;  // null: the caller's
  Payload payload = Payload::Index;      // what the index buffer holds (frame_payload)
  void current() const {
    if (context) context->make_current();
  }
  gl::Program project_depth{"project_depth.comp"}, project_index{"project_index.comp"},
      project_resolve{"project_resolve.comp"}, pyramid{"pyramid.comp"},
      level_fixed{"level_fixed.comp"}, level_depth{"level_depth.comp"},
      density_cells{"density_cells.comp"}, density_median{"density_median.comp"},
      level_density{"level_density.comp"}, occlusion{"occlusion.comp"}, keep_all{"keep_all.comp"},
      albedo{"albedo.comp"}, fill_init{"fill_init.comp"}, fill_pull{"fill_pull.comp"},
      occupancy_pull{"occupancy_pull.comp"}, background{"background.comp"},
      fill_push{"fill_push.comp"}, fill_final{"fill_final.comp"}, shade_log{"shade_log.comp"},
      shade{"shade.comp"}, floor_stream{"floor_stream.comp"}, floor_touch{"floor_touch.comp"};

  // The cloud, uploaded once, in chunks that fit one binding and one dispatch.
  struct Chunk {
    size_t first = 0, count = 0;
    gl::Buffer positions, colors, intensity;
  };
  std::vector<Chunk> chunks;
  PointBatches batches;
  std::vector<uint32_t> visible;  // per batch, uploaded per frame
  gl::Buffer visible_buf;
  std::array<float, 2> intensity{0, 1};

  // Frame buffers.
  gl::Buffer depth_bits, index, counters, point_depth, z0, zup, srcup, level, mask, cells, closed,
      filled, weight, log_depth, color;
  std::vector<gl::Buffer> fill_w, fill_v, occ;

  // The last frame's layout.
  Size image;
  std::vector<Size> pyr;            // pyramid level sizes
  std::vector<uint32_t> pyr_offset; // first texel of levels 1.. in zup / srcup (0 for level 0)
  std::vector<Size> fill_size;      // fill level sizes
  int occ_top = 0;                  // top occupancy level of the background test
  Size grid;
  int cell = 16;
  Camera camera;
  bool pyramid_built = false;

  bool timers = false;  // GL_TIME_ELAPSED queries work
  GLuint queries[kStages] = {};
  RenderStats stats;
  Frame frame;
  std::vector<uint32_t> read_u;                 // readback scratch, reused
  std::vector<std::array<float, 4>> read_v;

  void begin(Stage s, Timer& t) {
    if (timers) glBeginQuery(GL_TIME_ELAPSED, queries[s]);
    t = Timer();
  }
  // With queries the stage's time is read after the frame; without, it is
  // the wall time up to the stage's glFinish.
  void end(const Timer& t, double& ms) {
    if (timers) {
      glEndQuery(GL_TIME_ELAPSED);
    } else {
      glFinish();
      ms = t.ms();
    }
  }

  void upload_cloud(size_t chunk_points);
  void layout_frame(const Camera& cam, const RenderOptions& o);
  void draw(const Camera& cam, const RenderOptions& o);
  void stage_project(const Camera& cam);
  void stage_pyramid();
  void stage_levels(const RenderOptions& o, double param, const Camera& cam);
  void stage_occlusion(double threshold);
  void stage_fill(const RenderOptions& o, AlbedoSource source);
  void fill_level_pass(const gl::Program& pass, int from, int to);
  void stage_shade(const ShadeOptions& so);
  void set_level_uniforms(GLuint prog) const;
  size_t pixels() const { return size_t(image.w) * size_t(image.h); }
};

// ---- set-up ----------------------------------------------------------------

void GlRenderer::Impl::upload_cloud(size_t chunk_points) {
  const size_t n = cloud.size();
  GLint max_groups = 0;
  glGetIntegeri_v(GL_MAX_COMPUTE_WORK_GROUP_COUNT, 0, &max_groups);
  // A chunk fits one binding (12 bytes a point) and one 1D dispatch, and is
  // a whole number of culling batches.
  size_t per = std::min<size_t>({size_t(1) << 22, gl::max_binding_bytes() / 12,
                                 size_t(max_groups) * SSVIS_LOCAL_1D});
  if (chunk_points > 0) per = std::min(per, chunk_points);
  per = std::max<size_t>(SSVIS_BATCH, per / SSVIS_BATCH * SSVIS_BATCH);
  for (size_t first = 0; first < n; first += per) {
    Chunk& c = chunks.emplace_back();
    c.first = first;
    c.count = std::min(per, n - first);
    c.positions.ensure(c.count * 12, "point positions");
    c.positions.upload(cloud.positions.data() + first, c.count * 12);
    if (cloud.has_color()) {
      c.colors.ensure(c.count * 4, "point colors");
      c.colors.upload(cloud.colors.data() + first, c.count * 4);
    }
    if (cloud.has_intensity()) {
      c.intensity.ensure(c.count * 4, "point intensities");
      c.intensity.upload(cloud.intensity.data() + first, c.count * 4);
    }
  }
  batches = make_batches(cloud, SSVIS_BATCH, false);  // whole batches only: the shaders cull by them
  visible.assign(batches.bounds.size(), 1u);
  visible_buf.ensure(visible.size() * 4, "batch flags");
  counters.ensure(C_COUNT * 4, "counters");
}

// Sizes every buffer for this frame; buffers only grow.
void GlRenderer::Impl::layout_frame(const Camera& cam, const RenderOptions& o) {
  image = {cam.width, cam.height};
  camera = cam;
  const size_t np = pixels();
  depth_bits.ensure(np * 4, "depth image");
  index.ensure(np * 4, "index image");
  point_depth.ensure(np * 4, "point depth image");
  z0.ensure(np * 4, "depth pyramid");
  level.ensure(np * 4, "level map");
  mask.ensure(np * 4, "mask");
  closed.ensure(np * 4, "background sectors");
  filled.ensure(np * 16, "filled image");
  weight.ensure(np * 4, "fill weights");
  log_depth.ensure(np * 4, "log depth");
  color.ensure(np * 4, "color image");

  // Pyramid: deep enough for the largest neighbourhood and the depth rule's
  // 8x8 smoothing (as build_depth_pyramid is called by the CPU Renderer).
  const int levels = std::min(std::max(o.max_level, 3) + 1, SSVIS_MAX_LEVELS);
  pyr.assign(1, image);
  pyr_offset.assign(1, 0);
  uint32_t off = 0;
  for (int k = 1; k < levels; ++k) {
    pyr.push_back(half(pyr.back()));
    pyr_offset.push_back(off);
    off += uint32_t(pyr.back().w) * uint32_t(pyr.back().h);
  }
  zup.ensure(size_t(off) * 4, "depth pyramid");
  srcup.ensure(size_t(off) * 4, "depth pyramid sources");

  // Fill levels: 0 is the image; stop at 1x1 or at options.fill.levels.
  fill_size.assign(1, image);
  for (Size s = image; int(fill_size.size()) <= std::max(0, o.fill.levels) && (s.w > 1 || s.h > 1);) {
    s = half(s);
    fill_size.push_back(s);
  }
  if (fill_w.size() < fill_size.size()) {
    fill_w.resize(fill_size.size());
    fill_v.resize(fill_size.size());
  }
  for (size_t k = 0; k < fill_size.size(); ++k) {
    const size_t n = size_t(fill_size[k].w) * size_t(fill_size[k].h);
    fill_w[k].ensure(n * 4, "fill weights");
    fill_v[k].ensure(n * 16, "fill values");
  }
  occ_top = std::min(int(fill_size.size()) - 1, o.fill.background_levels);
  if (int(occ.size()) < occ_top + 1) occ.resize(size_t(occ_top + 1));
  for (int k = 0; k <= occ_top; ++k)
    occ[size_t(k)].ensure(size_t(fill_size[size_t(k)].w) * size_t(fill_size[size_t(k)].h) * 4,
                          "occupancy");

  cell = std::max(1, o.density_cell);
  grid = {(image.w + cell - 1) / cell, (image.h + cell - 1) / cell};
  cells.ensure(size_t(grid.w) * size_t(grid.h) * sizeof(GlCell), "density grid");
}

void GlRenderer::Impl::set_level_uniforms(GLuint prog) const {
  GLint sizes[2 * SSVIS_MAX_LEVELS] = {};
  GLuint offs[SSVIS_MAX_LEVELS] = {};
  for (size_t k = 0; k < pyr.size(); ++k) {
    sizes[2 * k] = pyr[k].w, sizes[2 * k + 1] = pyr[k].h;
    offs[k] = pyr_offset[k];
  }
  glProgramUniform2iv(prog, U_LEVEL_SIZE, SSVIS_MAX_LEVELS, sizes);
  glProgramUniform1uiv(prog, U_LEVEL_OFFSET, SSVIS_MAX_LEVELS, offs);
}

// ---- stages ----------------------------------------------------------------

void GlRenderer::Impl::stage_project(const Camera& cam) {
  // Whole batches out of view are skipped (the CPU's test, so both cull the
  // same points; a group of batches out of view skips its batches' tests);
  // the flags are a few kB a frame.
  const ViewTransform view = view_transform(cloud, cam);
  const size_t nb = batches.bounds.size();
  // (Batches without their groups' bounds are tested one by one, as
  // project() does.)
  const bool grouped = batches.group_bounds.size() == (nb + kGroupRuns - 1) / kGroupRuns;
  for (size_t g = 0; g * kGroupRuns < nb; ++g) {
    const size_t b0 = g * kGroupRuns, b1 = std::min(nb, b0 + kGroupRuns);
    const bool group = !grouped || group_in_view(batches.group_bounds[g], view);
    for (size_t b = b0; b < b1; ++b) visible[b] = group && box_in_view(batches.bounds[b], view) ? 1u : 0u;
  }
  if (!visible.empty()) visible_buf.upload(visible.data(), visible.size() * 4);
  depth_bits.fill_u32(SSVIS_NO_POINT, pixels() * 4);
  index.fill_u32(SSVIS_NO_POINT, pixels() * 4);

  const bool carried = payload != Payload::Index;
  glProgramUniform1i(project_index.id(), U_FLAGS,
                     (carried ? F_CARRIED : 0) | (payload == Payload::Color ? F_COLOR : 0));
  for (const gl::Program* p : {&project_depth, &project_index}) {
    const GLuint id = p->id();
    glProgramUniform2i(id, U_SIZE, image.w, image.h);
    glProgramUniform1fv(id, U_R, 9, view.R);
    glProgramUniform3f(id, U_T, view.t[0], view.t[1], view.t[2]);
    glProgramUniform4f(id, U_INTRINSICS, view.fx, view.fy, view.cx, view.cy);
    glProgramUniform1f(id, U_NEAR, view.near);
  }
  visible_buf.bind(B_VISIBLE);
  depth_bits.bind(B_DEPTH_BITS);
  index.bind(B_INDEX);
  counters.bind(B_COUNTERS);
  // All depths first, then the index pass reads the final minima.
  for (const gl::Program* p : {&project_depth, &project_index})
    for (const Chunk& c : chunks) {
      glProgramUniform1ui(p->id(), U_COUNT, GLuint(c.count));
      glProgramUniform1ui(p->id(), U_FIRST, GLuint(c.first));
      c.positions.bind(B_POSITIONS);
      if (carried && p == &project_index) (payload == Payload::Color ? c.colors : c.intensity).bind(B_ATTRIB);
      p->dispatch_1d(c.count);
    }
  point_depth.bind(B_POINT_DEPTH);
  z0.bind(B_Z0);
  glProgramUniform2i(project_resolve.id(), U_SIZE, image.w, image.h);
  project_resolve.dispatch_2d(image.w, image.h);
}

void GlRenderer::Impl::stage_pyramid() {
  const GLuint id = pyramid.id();
  z0.bind(B_Z0);
  zup.bind(B_ZUP);
  srcup.bind(B_SRCUP);
  for (size_t k = 1; k < pyr.size(); ++k) {
    glProgramUniform2i(id, U_SIZE, pyr[k].w, pyr[k].h);
    glProgramUniform2i(id, U_IN_SIZE, pyr[k - 1].w, pyr[k - 1].h);
    glProgramUniform1ui(id, U_IN_OFFSET, pyr_offset[k - 1]);
    glProgramUniform1ui(id, U_OUT_OFFSET, pyr_offset[k]);
    glProgramUniform1i(id, U_LEVEL, int(k));
    pyramid.dispatch_2d(pyr[k].w, pyr[k].h);
  }
  pyramid_built = true;
}

void GlRenderer::Impl::stage_levels(const RenderOptions& o, double param, const Camera& cam) {
  index.bind(B_INDEX);
  level.bind(B_LEVEL);
  const int nl = std::min(o.max_level, kMaxLevels);
  if (o.method == Method::Fixed) {
    glProgramUniform2i(level_fixed.id(), U_SIZE, image.w, image.h);
    glProgramUniform1i(level_fixed.id(), U_LEVEL, int(param));
    level_fixed.dispatch_2d(image.w, image.h);
  } else if (o.method == Method::Depth) {
    const GLuint id = level_depth.id();
    const std::array<float, kMaxLevels> b = depth_level_bounds(param, o.max_level);
    glProgramUniform2i(id, U_SIZE, image.w, image.h);
    glProgramUniform1i(id, U_LEVEL, std::min(3, int(pyr.size()) - 1));
    glProgramUniform1i(id, U_TOP, nl);
    glProgramUniform1fv(id, U_BOUNDS, kMaxLevels, b.data());
    set_level_uniforms(id);
    z0.bind(B_Z0);
    zup.bind(B_ZUP);
    level_depth.dispatch_2d(image.w, image.h);
  } else if (o.method == Method::Density) {
    const std::array<float, kMaxLevels> b = density_level_bounds(param, o.max_level);
    const bool relative = o.e_cells > 0 && cam.fx > 0;
    int flags = (relative ? F_RELATIVE_E : 0) | (o.median ? F_MEDIAN : 0);
    point_depth.bind(B_POINT_DEPTH);
    cells.bind(B_CELLS);
    // Each program is given only the uniforms it declares (setting another
    // location is an error).
    for (const gl::Program* p : {&density_cells, &level_density}) {
      glProgramUniform2i(p->id(), U_SIZE, image.w, image.h);
      glProgramUniform1i(p->id(), U_CELL, cell);
    }
    for (const gl::Program* p : {&density_cells, &density_median, &level_density})
      glProgramUniform2i(p->id(), U_GRID, grid.w, grid.h);
    for (const gl::Program* p : {&density_cells, &density_median})
      glProgramUniform1i(p->id(), U_FLAGS, flags);
    const GLuint id = density_cells.id();
    glProgramUniform1f(id, U_PARAM, float(o.e));
    glProgramUniform1f(id, U_THRESHOLD, relative ? float(o.e_cells * cell / cam.fx) : 0.0f);
    glProgramUniform1i(id, U_TOP, nl);
    glProgramUniform1fv(id, U_BOUNDS, kMaxLevels, b.data());
    density_cells.dispatch(GLuint(grid.w), GLuint(grid.h), 1);  // one group per cell
    density_median.dispatch_2d(grid.w, grid.h);
    level_density.dispatch_2d(image.w, image.h);
  }
}

void GlRenderer::Impl::stage_occlusion(double threshold) {
  const GLuint id = occlusion.id();
  const float cx = float(camera.cx), cy = float(camera.cy);
  glProgramUniform2i(id, U_SIZE, image.w, image.h);
  glProgramUniform4f(id, U_CAMERA, cx - 0.5f, cy - 0.5f, float(1.0 / camera.fx),
                     float(1.0 / camera.fy));
  glProgramUniform1f(id, U_THRESHOLD, float(threshold * 8.0));
  glProgramUniform1i(id, U_TOP, int(pyr.size()) - 1);
  set_level_uniforms(id);
  z0.bind(B_Z0);
  zup.bind(B_ZUP);
  srcup.bind(B_SRCUP);
  level.bind(B_LEVEL);
  mask.bind(B_MASK);
  counters.bind(B_COUNTERS);
  occlusion.dispatch_2d(image.w, image.h);
}

// One pull or push pass: fill level `from` is read, level `to` written.
void GlRenderer::Impl::fill_level_pass(const gl::Program& pass, int from, int to) {
  const Size in = fill_size[size_t(from)], out = fill_size[size_t(to)];
  glProgramUniform2i(pass.id(), U_SIZE, out.w, out.h);
  glProgramUniform2i(pass.id(), U_IN_SIZE, in.w, in.h);
  fill_w[size_t(from)].bind(B_FILL_W_IN);
  fill_v[size_t(from)].bind(B_FILL_V_IN);
  fill_w[size_t(to)].bind(B_FILL_W_OUT);
  fill_v[size_t(to)].bind(B_FILL_V_OUT);
  pass.dispatch_2d(out.w, out.h);
}

void GlRenderer::Impl::stage_fill(const RenderOptions& o, AlbedoSource source) {
  const int W = image.w, H = image.h;
  // Albedo of each pixel's winner, chunk by chunk (in one pass where the
  // index buffer holds the colors or intensities), into level 0's rgb.
  const bool from_points = source != AlbedoSource::Gray;
  if (from_points) {
    const GLuint id = albedo.id();
    const float iscale = intensity[1] > intensity[0] ? 1.0f / (intensity[1] - intensity[0]) : 0.0f;
    glProgramUniform2i(id, U_SIZE, W, H);
    const bool carried = payload != Payload::Index;  // the index buffer holds the colors or intensities
    glProgramUniform1i(id, U_FLAGS, (source == AlbedoSource::Color ? F_COLOR : 0) | (carried ? F_CARRIED : 0));
    glProgramUniform2f(id, U_INTENSITY, intensity[0], iscale);
    index.bind(B_INDEX);
    fill_v[0].bind(B_FILL_V_OUT);
    if (carried) {
      albedo.dispatch_2d(W, H);  // one pass for all pixels: no chunk's attributes are read
    } else {
      for (const Chunk& c : chunks) {
        (source == AlbedoSource::Color ? c.colors : c.intensity).bind(B_ATTRIB);
        glProgramUniform1ui(id, U_COUNT, GLuint(c.count));
        glProgramUniform1ui(id, U_FIRST, GLuint(c.first));
        albedo.dispatch_2d(W, H);
      }
    }
  }
  glProgramUniform2i(fill_init.id(), U_SIZE, W, H);
  glProgramUniform1i(fill_init.id(), U_FLAGS, from_points ? F_COLOR : 0);
  mask.bind(B_MASK);
  point_depth.bind(B_POINT_DEPTH);
  fill_w[0].bind(B_FILL_W_OUT);
  fill_v[0].bind(B_FILL_V_OUT);
  occ[0].bind(B_OCC_OUT);
  fill_init.dispatch_2d(W, H);

  const int levels = int(fill_size.size());
  for (int k = 1; k < levels; ++k) fill_level_pass(fill_pull, k - 1, k);

  // Background test: occupancy pyramid, then closed sectors level by level.
  if (o.fill.background_sectors > 0) {
    for (int k = 1; k <= occ_top; ++k) {
      const Size c = fill_size[size_t(k - 1)], p = fill_size[size_t(k)];
      glProgramUniform2i(occupancy_pull.id(), U_SIZE, p.w, p.h);
      glProgramUniform2i(occupancy_pull.id(), U_IN_SIZE, c.w, c.h);
      occ[size_t(k - 1)].bind(B_OCC_IN);
      occ[size_t(k)].bind(B_OCC_OUT);
      occupancy_pull.dispatch_2d(p.w, p.h);
    }
    closed.bind(B_CLOSED);
    for (int k = 0; k <= occ_top; ++k) {
      const GLuint id = background.id();
      glProgramUniform2i(id, U_SIZE, W, H);
      glProgramUniform2i(id, U_IN_SIZE, fill_size[size_t(k)].w, fill_size[size_t(k)].h);
      glProgramUniform1i(id, U_LEVEL, k);
      glProgramUniform1i(id, U_FLAGS, k == 0 ? F_FIRST : 0);
      occ[size_t(k)].bind(B_OCC_IN);
      background.dispatch_2d(W, H);
    }
  }

  for (int k = levels - 2; k >= 0; --k) {
    glProgramUniform1i(fill_push.id(), U_FLAGS, k == 0 ? F_FIRST : 0);  // level 0: each column's rows first
    fill_level_pass(fill_push, k + 1, k);
  }

  const GLuint id = fill_final.id();
  glProgramUniform2i(id, U_SIZE, W, H);
  glProgramUniform2i(id, U_IN_SIZE, fill_size[size_t(occ_top)].w, fill_size[size_t(occ_top)].h);
  glProgramUniform1i(id, U_TOP, occ_top);
  glProgramUniform1i(id, U_SECTORS, std::max(0, o.fill.background_sectors));
  fill_w[0].bind(B_FILL_W_IN);
  fill_v[0].bind(B_FILL_V_IN);
  mask.bind(B_MASK);
  closed.bind(B_CLOSED);
  filled.bind(B_FILLED);
  weight.bind(B_WEIGHT);
  fill_final.dispatch_2d(W, H);
}

void GlRenderer::Impl::stage_shade(const ShadeOptions& so) {
  const int W = image.w, H = image.h;
  filled.bind(B_FILLED);
  weight.bind(B_WEIGHT);
  log_depth.bind(B_LOG_DEPTH);
  color.bind(B_COLOR);
  if (so.edl) {
    glProgramUniform2i(shade_log.id(), U_SIZE, W, H);
    shade_log.dispatch_2d(W, H);
  }
  const GLuint id = shade.id();
  glProgramUniform2i(id, U_SIZE, W, H);
  glProgramUniform1i(id, U_FLAGS, so.edl ? F_EDL : 0);
  glProgramUniform3f(id, U_BACKGROUND, so.background.r / 255.0f, so.background.g / 255.0f,
                     so.background.b / 255.0f);
  glProgramUniform2f(id, U_EDL, float(so.edl_strength), float(std::max(1, so.edl_radius)));
  shade.dispatch_2d(W, H);
}

void GlRenderer::Impl::draw(const Camera& cam, const RenderOptions& o) {
  validate(o);
  validate_camera(cam);
  const ShadingChoice shading = choose_shading(cloud, o.shade);
  current();

  RenderStats& st = stats;
  st = initial_stats(o);
  Timer total, t;
  layout_frame(cam, o);
  const uint32_t zero[C_COUNT] = {};
  counters.upload(zero, sizeof zero);

  st.filled_depth = o.fill.depth || shading.edl;  // what render() reads back
  payload = frame_payload(o, shading.source);
  begin(kProject, t);
  stage_project(cam);
  end(t, st.ms_project);
  if (o.method == Method::None) {
    begin(kOcclusion, t);
    glProgramUniform2i(keep_all.id(), U_SIZE, image.w, image.h);
    index.bind(B_INDEX);
    mask.bind(B_MASK);
    counters.bind(B_COUNTERS);
    keep_all.dispatch_2d(image.w, image.h);
    end(t, st.ms_occlusion);
    pyramid_built = false;
  } else {
    begin(kPyramid, t);
    stage_pyramid();
    end(t, st.ms_pyramid);
    begin(kLevels, t);
    stage_levels(o, st.param, cam);
    end(t, st.ms_levels);
    begin(kOcclusion, t);
    stage_occlusion(o.threshold);
    end(t, st.ms_occlusion);
  }
  begin(kFill, t);
  stage_fill(o, shading.source);
  end(t, st.ms_fill);
  begin(kShade, t);
  ShadeOptions so = o.shading;
  so.edl = shading.edl;
  stage_shade(so);
  end(t, st.ms_shade);

  uint32_t c[C_COUNT];
  counters.download(c, sizeof c);  // waits for the frame
  if (const GLenum err = glGetError(); err != GL_NO_ERROR)
    throw Error(ErrorKind::Internal, "the GL backend's frame raised OpenGL error " + hex(err) +
                                         " (SSVIS_GL_DEBUG=1 names the pass)");
  st.ms_total = total.ms();
  if (timers) {
    double* ms[kStages] = {&st.ms_project, &st.ms_pyramid, &st.ms_levels, &st.ms_occlusion,
                           &st.ms_fill, &st.ms_shade};
    for (int s = 0; s < kStages; ++s) {
      if (o.method == Method::None && (s == kPyramid || s == kLevels)) continue;
      GLuint64 ns = 0;
      glGetQueryObjectui64v(queries[s], GL_QUERY_RESULT, &ns);
      *ms[s] = double(ns) * 1e-6;
    }
  }
  st.project.points_in = cloud.size();
  st.project.culled = c[C_CULLED];
  st.project.projected = cloud.size() - c[C_CULLED];
  st.project.pixels = c[C_PIXELS];
  st.removed = c[C_REMOVED];
  st.kept = c[C_KEPT];
}

// ---- the public class --------------------------------------------------------

GlRenderer::GlRenderer(const PointCloud& cloud, const GlOptions& options)
    : impl_((validate_cloud(cloud), std::make_unique<Impl>(cloud, options.own_context))) {
  Impl& m = *impl_;
  m.intensity = intensity_range(cloud);
  m.upload_cloud(options.chunk_points);
  glGenQueries(kStages, m.queries);
  // Does the driver time? llvmpipe answers 0 or 1 ns for any work; 16 MB
  // of clears take microseconds on any GPU.
  gl::Buffer probe;
  probe.ensure(size_t(4) << 20, "timer probe");
  glBeginQuery(GL_TIME_ELAPSED, m.queries[0]);
  for (int i = 0; i < 4; ++i) probe.fill_u32(uint32_t(i), probe.bytes());
  glEndQuery(GL_TIME_ELAPSED);
  GLuint64 ns = 0;
  glGetQueryObjectui64v(m.queries[0], GL_QUERY_RESULT, &ns);
  m.timers = ns >= 1000;
}

GlRenderer::~GlRenderer() {
  if (impl_) {
    impl_->current();
    glDeleteQueries(kStages, impl_->queries);
  }
}

void GlRenderer::draw(const Camera& camera, const RenderOptions& options) {
  impl_->draw(camera, options);
}

const Frame& GlRenderer::render(const Camera& camera, const RenderOptions& options) {
  Impl& m = *impl_;
  m.draw(camera, options);
  const size_t np = m.pixels();
  const int W = m.image.w, H = m.image.h;
  Frame& f = m.frame;
  std::vector<uint32_t>& u = m.read_u;
  u.resize(np);
  m.color.download(u.data(), np * 4);
  f.color.reshape(W, H);
  for (size_t i = 0; i < np; ++i) f.color.data[i] = Rgb8{red(u[i]), green(u[i]), blue(u[i])};
  m.mask.download(u.data(), np * 4);
  f.mask.reshape(W, H);
  for (size_t i = 0; i < np; ++i) f.mask.data[i] = uint8_t(u[i]);
  f.point_depth.reshape(W, H);
  m.point_depth.download(f.point_depth.data.data(), np * 4);
  // The filled depths, as the CPU's Frame holds them (see Frame::depth):
  // without fill.depth and eye-dome lighting, not read back at all.
  if (!m.stats.filled_depth) {
    f.depth = Image<float>{};
    return f;
  }
  std::vector<std::array<float, 4>>& v = m.read_v;
  v.resize(np);
  m.filled.download(v.data(), np * 16);
  f.depth.reshape(W, H);
  for (size_t i = 0; i < np; ++i) f.depth.data[i] = v[i][3];
  return f;
}

const RenderStats& GlRenderer::stats() const { return impl_->stats; }

unsigned GlRenderer::color_buffer() const { return impl_->color.id(); }

bool GlRenderer::gpu_timers() const { return impl_->timers; }

std::string GlRenderer::describe() const {
  impl_->current();
  const char* r = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  const char* v = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  return std::string("gl: ") + (r ? r : "?") + ", OpenGL " + (v ? v : "?") + " via " +
         (impl_->context ? impl_->context->platform() : std::string("the caller's context")) +
         (impl_->timers ? "" : "; stage times are glFinish-bracketed wall times");
}

BenchFloors GlRenderer::measure_floors(int width, int height) {
  Impl& m = *impl_;
  m.current();
  BenchFloors f;
  // Wall time around glFinish, or the GPU's own clock when it has one.
  auto time = [&](auto&& work) {
    double best = 1e300;
    for (int rep = 0; rep < 5; ++rep) {
      glFinish();
      Timer t;
      if (m.timers) glBeginQuery(GL_TIME_ELAPSED, m.queries[0]);
      work();
      double ms = 0;
      if (m.timers) {
        glEndQuery(GL_TIME_ELAPSED);
        GLuint64 ns = 0;
        glGetQueryObjectui64v(m.queries[0], GL_QUERY_RESULT, &ns);
        ms = double(ns) * 1e-6;
      } else {
        glFinish();
        ms = t.ms();
      }
      best = std::min(best, ms);
    }
    return best;
  };
  m.counters.bind(B_COUNTERS);
  // The positions, and the colors or intensities the keys carry at the
  // default options (which the bench renders with), as on the CPU.
  const Payload carried = frame_payload(RenderOptions{}, choose_shading(m.cloud, ShadeMode::Auto).source);
  f.stream_bytes = double(m.cloud.size()) * (carried != Payload::Index ? 16 : 12);
  glProgramUniform1i(m.floor_stream.id(), U_FLAGS, carried != Payload::Index ? F_CARRIED : 0);
  f.stream_ms = time([&] {
    for (const Impl::Chunk& c : m.chunks) {
      glProgramUniform1ui(m.floor_stream.id(), U_COUNT, GLuint(c.count));
      c.positions.bind(B_POSITIONS);
      if (carried != Payload::Index) (carried == Payload::Color ? c.colors : c.intensity).bind(B_ATTRIB);
      m.floor_stream.dispatch_1d(c.count);
    }
  });
  // 64 bytes a pixel: 16 words, as rows of the image width; where that
  // exceeds one binding, fewer rows and the time scaled up.
  const int want_rows = height * 16;
  const int rows = int(std::min<size_t>(size_t(want_rows), gl::max_binding_bytes() / (size_t(width) * 4)));
  gl::Buffer words;
  words.ensure(size_t(width) * size_t(rows) * 4, "floor buffer");
  words.bind(B_COLOR);
  f.framebuffer_bytes = double(width) * want_rows * 4;
  glProgramUniform2i(m.floor_touch.id(), U_SIZE, width, rows);
  f.framebuffer_ms = double(want_rows) / double(rows) * time([&] {
    glProgramUniform1i(m.floor_touch.id(), U_FLAGS, F_FIRST);
    m.floor_touch.dispatch_2d(width, rows);
    glProgramUniform1i(m.floor_touch.id(), U_FLAGS, 0);
    m.floor_touch.dispatch_2d(width, rows);
  });
  return f;
}

void GlRenderer::read_winners(Image<uint32_t>& out) const {
  const Impl& m = *impl_;
  check_winners_kept(m.payload);
  m.current();
  out.reshape(m.image.w, m.image.h);
  m.index.download(out.data.data(), m.pixels() * 4);
}

void GlRenderer::read_points(PointImage& out) const {
  const Impl& m = *impl_;
  m.current();
  const size_t np = m.pixels();
  out.depth.reshape(m.image.w, m.image.h);
  out.index.reshape(m.image.w, m.image.h);
  out.payload = m.payload;
  m.point_depth.download(out.depth.data.data(), np * 4);
  m.index.download(out.index.data.data(), np * 4);
}

void GlRenderer::read_pyramid(DepthPyramid& out) const {
  const Impl& m = *impl_;
  m.current();
  if (!m.pyramid_built) fail_usage("read_pyramid: the last frame built no pyramid (method none)");
  out.cx = float(m.camera.cx);
  out.cy = float(m.camera.cy);
  out.inv_fx = float(1.0 / m.camera.fx);
  out.inv_fy = float(1.0 / m.camera.fy);
  out.z.resize(m.pyr.size());
  out.src.resize(m.pyr.size());
  for (size_t k = 0; k < m.pyr.size(); ++k) {
    const int w = m.pyr[k].w, h = m.pyr[k].h;
    out.z[k].reshape(w, h);
    out.src[k].reshape(w, h);
    const size_t n = size_t(w) * size_t(h);
    if (k == 0) {
      m.z0.download(out.z[0].data.data(), n * 4);
      out.src[0] = Image<uint32_t>();  // as on the CPU: level 0 stores no sources
    } else {
      m.zup.download(out.z[k].data.data(), n * 4, size_t(m.pyr_offset[k]) * 4);
      m.srcup.download(out.src[k].data.data(), n * 4, size_t(m.pyr_offset[k]) * 4);
    }
  }
  out.derive_positions();  // not stored on the GPU: the shader rebuilds them from the sources
}

void GlRenderer::read_levels(LevelMap& out) const {
  const Impl& m = *impl_;
  m.current();
  download_bytes(m.level, m.image.w, m.image.h, out.level);
}

void GlRenderer::read_density_grid(DensityGrid& out) const {
  const Impl& m = *impl_;
  m.current();
  const int gw = m.grid.w, gh = m.grid.h;
  std::vector<GlCell> c(size_t(gw) * size_t(gh));
  m.cells.download(c.data(), c.size() * sizeof(GlCell));
  out.cell = m.cell;
  out.zmin.reshape(gw, gh);
  out.front_count.reshape(gw, gh);
  out.sigma.reshape(gw, gh);
  out.raw_level.reshape(gw, gh);
  out.cell_level.reshape(gw, gh);
  for (size_t i = 0; i < c.size(); ++i) {
    out.zmin.data[i] = c[i].zmin;
    out.front_count.data[i] = c[i].front_count;
    out.sigma.data[i] = c[i].sigma;
    out.raw_level.data[i] = int8_t(c[i].raw_level);
    out.cell_level.data[i] = int8_t(c[i].cell_level);
  }
}

void GlRenderer::read_mask(OcclusionMask& out) const {
  const Impl& m = *impl_;
  m.current();
  download_bytes(m.mask, m.image.w, m.image.h, out.code);
  out.removed = m.stats.removed;
  out.kept = m.stats.kept;
}

void GlRenderer::read_filled(FilledImage& out) const {
  const Impl& m = *impl_;
  m.current();
  const size_t np = m.pixels();
  std::vector<std::array<float, 4>> v(np);
  m.filled.download(v.data(), np * 16);
  out.depth.reshape(m.image.w, m.image.h);
  out.color.reshape(m.image.w, m.image.h);
  out.weight.reshape(m.image.w, m.image.h);
  m.weight.download(out.weight.data.data(), np * 4);
  for (size_t i = 0; i < np; ++i) {
    out.depth.data[i] = v[i][3];
    out.color.data[i] = Vec3f{v[i][0], v[i][1], v[i][2]};
  }
}

}  // namespace ssvis
