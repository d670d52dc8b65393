// The benchmark behind `ssvis bench`: frames along a camera path, per-stage
// medians and spreads, and the memory floors the stages are measured
// against (issue: speed on the CPU).
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/render.hpp"

namespace ssvis {

struct BenchOptions {
  int width = 1024, height = 1024;
  int frames = 30;  // per method; the methods take turns view by view
  std::vector<Method> methods{Method::None, Method::Fixed, Method::Depth, Method::Density};
  bool room_path = true;  // camera path through the built-in room (else an orbit of the cloud)
  // The path's views, in order and repeated to `frames`, instead of the
  // built-in path (empty: that path). Each must be width x height.
  std::vector<Camera> cameras;
  Backend backend = Backend::Cpu;
  // CPU: the points moved into 2 MiB pages before the floors and the frames
  // (Renderer::use_huge_pages), as a renderer that draws many frames would.
  bool huge_pages = true;
  // false: the frames leave out the filled depth (RenderOptions::fill.depth
  // false), as `ssvis render` draws them without --depth.
  bool filled_depth = true;
  // Called after each timed frame with its view (0 .. frames - 1), method
  // and the renderer's statistics of it.
  std::function<void(int view, Method method, const RenderStats& stats)> on_frame;
};

struct Spread {
  double median = 0, p10 = 0, p90 = 0;  // milliseconds
};

struct BenchMethod {
  Method method = Method::Density;
  Spread total, project, pyramid, levels, occlusion, fill, shade;
  std::vector<double> frame_ms;  // each frame's total, in the path's order (ms)
  bool shaded_in_fill = false;  // fill is fill and shade (RenderStats::shaded_in_fill), shade 0
  bool filled_depth = true;     // every frame had the filled depth (RenderStats::filled_depth)
  int scattered_by_quarters = 0;  // CPU: frames whose scatter went round its chunks' quarters
  double fps = 0;             // 1000 / median total
  double points_per_s = 0;    // points in the cloud / median total
};

struct BenchFloors {
  // On the backend's device: all CPU threads, or the GPU.
  double stream_ms = 0;       // read every byte the projection reads (the positions, and the
                              // colors or intensities the keys carry at the default options)
  double stream_bytes = 0;
  double framebuffer_ms = 0;  // write and read every frame buffer of one frame once
  double framebuffer_bytes = 0;
  // CPU: each thread's time for its even share of the stream, all running
  // at once (the best of the runs for each; empty on the GPU). On the 2-core
  // VM one vCPU was seen at 1.7x the other's time (another tenant on its
  // core): every evenly split stage then waits for the slower thread.
  std::vector<double> thread_stream_ms;
  // run_bench: the stream floor's best before the frames and after them
  // (stream_ms is the lower). The VM's memory slows more than its cores in
  // its slow minutes, so the ratios to a floor that moved are uncertain.
  double stream_ms_before = 0, stream_ms_after = 0;
};

struct BenchResult {
  Backend backend = Backend::Cpu;
  std::string device;  // FrameRenderer::describe()
  size_t points = 0;
  int width = 0, height = 0, frames = 0, threads = 0;
  BenchFloors floors;
  std::vector<BenchMethod> methods;
  // Resident memory (Linux /proc/self/status), MiB: the cloud's arrays, and
  // what making the renderer and rendering every frame added (0 where it
  // cannot be read).
  double points_mib = 0, frame_state_mib = 0;
  double buffers_mib = 0;  // CPU: Renderer::memory_bytes() after the last frame
  // CPU, with BenchOptions::huge_pages: whether the kernel moved every part
  // of the points into 2 MiB pages, and the seconds it took.
  bool huge_pages_asked = false, huge_pages = false;
  double huge_pages_s = 0;
};

// The `n` cameras of the benchmark path: an ellipse through the built-in
// room, or an orbit of +-30 degrees around the cloud's default framing.
std::vector<Camera> bench_path(const PointCloud& cloud, bool room_path, int n, int width, int height);

// Error(Usage), naming `what` (a file, or "bench"), where a camera of
// options.cameras is not options.width x options.height: the floors are
// for one size. run_bench checks so; a caller that reads the cameras can
// check before loading the cloud.
void check_bench_cameras(const BenchOptions& options, const std::string& what);

BenchResult run_bench(const PointCloud& cloud, const BenchOptions& options);

// Floors alone (also used by the micro-benchmarks).
BenchFloors measure_floors(const PointCloud& cloud, int width, int height);

}  // namespace ssvis
