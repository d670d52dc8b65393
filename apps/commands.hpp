// The ssvis subcommands. Each takes its settings struct and returns an exit
// code; errors are thrown as ssvis::Error and mapped to exit codes by main.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "ssvis/camera.hpp"
#include "ssvis/render.hpp"

namespace ssvis::cli {

struct CameraArgs {
  std::string camera_file;           // Open3D JSON (one camera or a trajectory)
  std::optional<Vec3d> eye, target;  // --eye/--target
  Vec3d up{0, 0, 1};
  double fov = 60;                   // degrees, vertical
  int width = 1024, height = 1024;   // --size
  bool size_given = false;
};

struct RenderArgs {
  std::vector<std::string> inputs;  // one cloud, or tiles merged in order
  CameraArgs camera;
  RenderOptions options;
  std::vector<double> params;  // --param list; empty: the method's default
  std::string color, depth, point_depth, mask, stats;
  std::string save_camera;     // writes the cameras used (Open3D JSON)
  int repeat = 1;              // renders each frame this many times; stats give the median ms
  bool quiet = false;
  Backend backend = Backend::Cpu;
};

struct DemoArgs {
  std::string out = "out/demo";
  size_t points = 1'000'000;
  int width = 1024, height = 1024;
  uint64_t seed = 1;
  std::string save_cloud;  // optional PLY of the scanned scene
  Backend backend = Backend::Cpu;
};

int run_render(const RenderArgs& a);
int run_info(const std::vector<std::string>& paths);
int run_convert(const std::vector<std::string>& in, const std::string& out, bool quiet = false);
int run_demo(const DemoArgs& a);

struct EvalArgs {
  std::string out = "out/eval";
  bool quick = false;
  size_t points = 0;       // dense cloud; 0: 10M (quick 1M)
  std::string size;        // WxH; empty: 1024x1024 (quick 384x384)
  int frames = 0;          // timing frames; 0: 30 (quick 5)
  bool no_plots = false;
  uint64_t seed = 1;
  double e_cells = kDefaultFrontECells;
  bool quiet = false;      // no progress lines
};
int run_eval(const EvalArgs& a);

struct BenchArgs {
  std::vector<std::string> inputs;  // empty: the built-in room
  size_t points = 10'000'000;       // for the built-in room
  std::string size = "1024x1024";
  bool size_given = false;
  std::string camera;  // Open3D JSON: the path's views (else the built-in path)
  int frames = 30;
  std::string methods = "none,fixed,depth,density";
  std::string json;
  std::string compare;  // an earlier run's --json: each stage's median against it
  Backend backend = Backend::Cpu;
  bool huge_pages = true;  // BenchOptions::huge_pages
  bool filled_depth = true;  // BenchOptions::filled_depth
  bool quiet = false;      // no progress lines (warnings still go to stderr)
  double progress_s = 2;   // a progress line at most this often while the frames run; 0: every view
  // The best stream floor read on this machine, kept between runs (JSON):
  // the floor targets are judged against it. Empty: not read or written.
  std::string floor_record = default_floor_record();
  static std::string default_floor_record();  // $XDG_CACHE_HOME or ~/.cache: ssvis/bench_floors.json
};
int run_bench(const BenchArgs& a);

// Parsers shared with main: "WxH", "x,y,z", "R,G,B". Throw Error(Usage).
void parse_size(const std::string& s, int& w, int& h);
Vec3d parse_vec3(const std::string& s, const std::string& what);
Rgb8 parse_rgb(const std::string& s);
std::vector<double> parse_list(const std::string& s, const std::string& what);

// Replaces {view} and {param} in an output path.
std::string expand_path(const std::string& pattern, size_t view, double param);

}  // namespace ssvis::cli
