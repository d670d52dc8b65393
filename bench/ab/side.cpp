// One side of the A/B driver (bench/ab/run): a renderer of this tree's
// library, or, compiled with -Dssvis=ssvis_old -DSSVIS_AB_SIDE=ssvis_ab_old
// against another revision's headers, of that revision's library (built
// with its namespace renamed the same way), so that both link into one
// process. Only the API both revisions share is used here.
#include <string>
#include <vector>

#include "ab.hpp"
#include "ssvis/bench.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/io.hpp"
#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

#ifndef SSVIS_AB_SIDE
#define SSVIS_AB_SIDE ssvis_ab_new
#endif

namespace {
struct Side {
  ssvis::PointCloud cloud;
  std::vector<ssvis::Camera> cameras;
  ssvis::Renderer* renderer = nullptr;
};
Side* side = nullptr;
}  // namespace

AbTimes SSVIS_AB_SIDE(const AbSetup& s, int view) {
  using namespace ssvis;
  if (!side) {
    side = new Side;
    const bool room = s.input.empty();
    if (room) {
      ScanOptions so;
      so.points = s.points;
      side->cloud = scan_scene(make_indoor_scene(), so);
    } else {
      side->cloud = read_cloud(s.input);
    }
    sort_morton(side->cloud);  // as ssvis bench does
    side->cameras = bench_path(side->cloud, room, s.frames, s.width, s.height);
    side->renderer = new Renderer(side->cloud);
    // The points in 2 MiB pages, as ssvis bench has them, on a side that can.
    [](auto& r) {
      if constexpr (requires { r.use_huge_pages(); }) r.use_huge_pages();
    }(*side->renderer);
  }
  RenderOptions o;
  o.method = s.method == 'n' ? Method::None : s.method == 'f' ? Method::Fixed : s.method == 'd' ? Method::Depth : Method::Density;
  side->renderer->render(side->cameras[size_t(view) % side->cameras.size()], o);
  const RenderStats& r = side->renderer->stats();
  // The fill with the shading: a separate stage only with eye-dome lighting,
  // whose time was inside ms_fill before aead505.
  return {{r.ms_project, r.ms_pyramid, r.ms_levels, r.ms_occlusion, r.ms_fill + r.ms_shade, r.ms_total}};
}
