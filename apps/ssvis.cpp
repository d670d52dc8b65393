// ssvis: render raw point clouds with screen-space occlusion.
// Thin front end: parses the command line into settings structs and calls the
// subcommands (commands.cpp). Exit codes: 0 ok, 1 internal error, 2 bad
// usage, 3 bad input, 4 output failure, 5 the GL backend cannot run here.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "ssvis/error.hpp"

using namespace ssvis;

namespace {

const char* kMethodHelp =
    "occlusion rule: none (plain points + fill), fixed (one level, Pintus et al.), "
    "depth (L = p / z, Bouchiba et al.), density (L = p' / sqrt(sigma), Morishima & Ogawa)";

const char* kBackendHelp =
    "where the pipeline runs: cpu (all cores), or gl (OpenGL 4.5 compute shaders, headless "
    "through EGL: a GPU, or Mesa's llvmpipe in software); both give the same frames (with "
    "eye-dome lighting, within 1/255)";

std::string fmt(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "ssvis: renders raw point clouds with correct occlusion, without meshing.\n"
      "Each point is projected to one pixel, points seen through gaps between nearer\n"
      "points are removed, holes are filled by pull-push, and the image is shaded."};
  app.require_subcommand(1);
  app.footer(
      "Examples:\n"
      "  ssvis demo\n"
      "  ssvis info scan.las\n"
      "  ssvis render scan.ply --camera view.json --color out.png --stats stats.json\n"
      "  ssvis render scan.ply --camera view.json --backend gl --color out.png\n"
      "  ssvis render tiles/*.las --eye 2,1,1.6 --target 0,0,0.5 --method depth --param 100,150,200 "
      "--color out_{param}.png\n"
      "Exit codes: 0 ok, 1 internal error, 2 bad usage, 3 bad input, 4 output failure, 5 the GL backend cannot run here.");
  app.set_version_flag("--version", "ssvis 0.1.0");

  cli::RenderArgs r;
  std::string method = "density", params, size, eye, target, up = "0,0,1", shade = "auto",
              background;
  int threads = 0;
  auto* render = app.add_subcommand("render", "render a point cloud to images");
  render->add_option("input", r.inputs,
                     "point cloud(s): .ply .pcd .las .xyz .txt .pts .csv; several files (tiles) "
                     "are merged")
      ->required();
  auto* gcam = render->add_option_group("Camera", "default: frames the whole cloud");
  gcam->add_option("--camera", r.camera.camera_file,
                   "Open3D PinholeCameraParameters or PinholeCameraTrajectory JSON");
  gcam->add_option("--eye", eye, "camera centre x,y,z (world units)");
  gcam->add_option("--target", target, "point looked at x,y,z");
  gcam->add_option("--up", up, "up direction x,y,z (also for the default camera)")->capture_default_str();
  gcam->add_option("--fov", r.camera.fov, "vertical field of view, degrees")->capture_default_str();
  gcam->add_option("--size", size, "image size WxH for --eye and the default camera [1024x1024]");
  auto* gm = render->add_option_group("Occlusion");
  gm->add_option("--method", method, kMethodHelp)->capture_default_str();
  gm->add_option("--param", params,
                 "the rule's parameter, or a comma list (use {param} in output paths): "
                 "fixed: level 0..max-level [" + fmt(kDefaultFixedLevel) +
                     "]; depth: p, pixels x scene units [" + fmt(kDefaultDepthP) +
                     "]; density: p', dimensionless [" + fmt(kDefaultDensityP) + "]");
  gm->add_option("--threshold", r.options.threshold,
                 "mean sector openness below which a point is occluded, 0..2")
      ->capture_default_str();
  gm->add_option("--e", r.options.e,
                 "density rule: front-point depth threshold, scene units, used with --e-cells 0 "
                 "(the paper's rule)")
      ->capture_default_str();
  gm->add_option("--e-cells", r.options.e_cells,
                 "density rule: front-point threshold in cell widths at the cell's nearest depth "
                 "(scales with distance and resolution); 0 uses --e")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1000.0));
  gm->add_option("--cell", r.options.density_cell, "density rule: grid cell, pixels")
      ->capture_default_str();
  gm->add_flag("!--no-median", r.options.median, "density rule: skip the 3x3 median of levels");
  gm->add_option("--max-level", r.options.max_level,
                 "largest neighbourhood level (3 * 2^level pixels), 0..12")
      ->capture_default_str();
  auto* gf = render->add_option_group("Fill and shading");
  gf->add_option("--fill-levels", r.options.fill.levels,
                 "pull-push levels: holes up to about 2^levels pixels are filled, 0..16")
      ->capture_default_str();
  gf->add_option("--fill-background", r.options.fill.background_sectors,
                 "an empty pixel is filled when points surround it in at least this many of 8 "
                 "sectors (up to 48 px away); 0 fills every pixel")
      ->capture_default_str()
      ->check(CLI::Range(0, 8));
  gf->add_option("--shade", shade,
                 "auto (colors, else intensity, else eye-dome lighting), color, intensity, edl")
      ->capture_default_str();
  gf->add_option("--edl-strength", r.options.shading.edl_strength, "eye-dome lighting strength")
      ->capture_default_str();
  gf->add_option("--edl-radius", r.options.shading.edl_radius, "eye-dome lighting radius, pixels")
      ->capture_default_str();
  gf->add_option("--background", background, "background color R,G,B, 0..255 [0,0,0]");
  auto* go = render->add_option_group("Outputs", "paths may contain {view} and {param}");
  go->add_option("--color", r.color, "final image, 8-bit RGB PNG");
  go->add_option("--depth", r.depth,
                 "final filled depth, PFM float32, view-space z in scene units, 0 = unfilled");
  go->add_option("--point-depth", r.point_depth,
                 "depth of the projected points before removal and fill, PFM, 0 = no point");
  go->add_option("--mask", r.mask, "8-bit PNG: 0 no point, 128 removed as occluded, 255 kept");
  go->add_option("--stats", r.stats, "JSON: resolved options, point counts, ms per stage");
  go->add_option("--save-camera", r.save_camera, "write the camera(s) used as Open3D JSON");
  std::string backend = "cpu", bench_backend = "cpu";
  render->add_option("--backend", backend, kBackendHelp)->capture_default_str();
  render->add_option("--threads", threads, "worker threads of the cpu backend, 0 = all cores")
      ->capture_default_str();
  render->add_option("--repeat", r.repeat,
                     "render each frame N times; --stats then gives the median ms per stage")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  render->add_flag("-q,--quiet", r.quiet, "no progress output");

  std::vector<std::string> info_paths;
  auto* info = app.add_subcommand("info", "print a point cloud's size, bounds and attributes");
  info->add_option("file", info_paths, "point cloud file(s); several are merged")->required();

  std::vector<std::string> conv_args;
  auto* convert = app.add_subcommand("convert", "convert any supported cloud(s) to binary PLY");
  convert->add_option("files", conv_args, "INPUT... OUTPUT.ply: inputs are merged in order")
      ->required()
      ->expected(2, CLI::detail::expected_max_vector_size);
  bool convert_quiet = false;
  convert->add_flag("-q,--quiet", convert_quiet, "no progress output");

  cli::DemoArgs d;
  std::string demo_size;
  int demo_threads = 0;
  auto* demo = app.add_subcommand(
      "demo", "scan the built-in room, render views A and B with every method");
  demo->add_option("--out", d.out, "output folder")->capture_default_str();
  demo->add_option("--points", d.points, "points scanned")->capture_default_str();
  demo->add_option("--size", demo_size, "image size WxH [1024x1024]");
  demo->add_option("--seed", d.seed, "scanner seed")->capture_default_str();
  demo->add_option("--save-cloud", d.save_cloud, "also write the scanned cloud as PLY");
  std::string demo_backend = "cpu";
  demo->add_option("--backend", demo_backend, kBackendHelp)->capture_default_str();
  demo->add_option("--threads", demo_threads, "worker threads of the cpu backend, 0 = all cores")
      ->capture_default_str();

  cli::EvalArgs ev;
  auto* eval = app.add_subcommand(
      "eval", "reproduce the paper's experiment on the built-in room; writes REPORT.md");
  eval->add_option("--out", ev.out, "output folder")->capture_default_str();
  eval->add_flag("--quick", ev.quick, "small: 1M/100k points at 384x384, coarser sweeps (seconds)");
  eval->add_option("--points", ev.points, "dense cloud size (the sparse one is a tenth) [10M; quick 1M]")
      ->check(CLI::Range(size_t(1000), size_t(100'000'000)));
  eval->add_option("--size", ev.size, "image size WxH [1024x1024; quick 384x384]");
  eval->add_option("--frames", ev.frames, "frames timed per method [30; quick 5]")->check(CLI::Range(1, 100000));
  eval->add_option("--seed", ev.seed, "scanner and sampling seed")->capture_default_str();
  eval->add_flag("--no-plots", ev.no_plots, "skip tools/plot_eval.py (python3-matplotlib)");
  eval->add_option("--e-cells", ev.e_cells, "density rule: cell-relative front threshold (see render --help); 0: the paper's e = 0.04")
      ->capture_default_str()->check(CLI::Range(0.0, 1000.0));
  eval->add_flag("-q,--quiet", ev.quiet, "no progress output");

  cli::BenchArgs bn;
  int bench_threads = 0;
  auto* bench = app.add_subcommand(
      "bench", "time every stage along a camera path and compare with the memory floors");
  bench->add_option("input", bn.inputs, "point cloud(s); default: the built-in room");
  bench->add_option("--points", bn.points, "points of the built-in room")->capture_default_str()
      ->check(CLI::Range(size_t(1), size_t(200'000'000)));
  auto* bench_size = bench->add_option("--size", bn.size, "image size WxH")->capture_default_str();
  bench->add_option("--camera", bn.camera,
                    "Open3D camera or trajectory JSON: its views in turn, repeated to --frames, instead of the "
                    "built-in path (the file gives the size)");
  bench->add_option("--frames", bn.frames, "frames per method (median and 10/90% spread); the methods take turns view by view")
      ->capture_default_str()->check(CLI::Range(1, 100000));
  bench->add_option("--methods", bn.methods, "comma list of methods")->capture_default_str();
  bench->add_option("--json", bn.json, "also write the results as JSON");
  bench->add_option("--compare", bn.compare,
                    "an earlier run's --json: print each stage's median against it, and the frame and projection "
                    "over each run's own floor");
  bench->add_option("--floor-record", bn.floor_record,
                    "file that keeps the best stream floor this machine has read; the floor targets are judged "
                    "against the better of it and this run's floor")
      ->capture_default_str();
  bool no_floor_record = false;
  bench->add_flag("--no-floor-record", no_floor_record, "judge against this run's floor alone; read and write no record");
  bool bench_small_pages = false;
  bench->add_flag("--no-huge-pages", bench_small_pages,
                  "cpu backend: leave the points in the pages they were loaded into (by default they are moved into "
                  "2 MiB pages first, as a renderer of many frames would; the frame buffers are allocated in them either way, "
                  "where the kernel allows)");
  bool bench_no_depth = false;
  bench->add_flag("--no-depth", bench_no_depth,
                  "frames without the filled depth, as render draws them without --depth (the fill stores no depth)");
  bench->add_option("--backend", bench_backend, kBackendHelp)->capture_default_str();
  bench->add_option("--threads", bench_threads, "worker threads of the cpu backend, 0 = all cores")
      ->capture_default_str();
  bench->add_option("--progress", bn.progress_s,
                    "while the frames run, a progress line on stderr at most every SECONDS (0: after every view)")
      ->capture_default_str()->check(CLI::Range(0.0, 1e6));
  bench->add_flag("-q,--quiet", bn.quiet, "no progress output (warnings still go to stderr)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "Error: %s\nRun 'ssvis --help' or 'ssvis SUBCOMMAND --help'.\n", e.what());
    return int(ErrorKind::Usage);
  }

  try {
    if (*render) {
      set_thread_count(threads);
      r.options.method = parse_method(method);
      r.backend = parse_backend(backend);
      if (!params.empty()) r.params = cli::parse_list(params, "--param");
      if (!size.empty()) {
        cli::parse_size(size, r.camera.width, r.camera.height);
        r.camera.size_given = true;
      }
      if (!r.camera.camera_file.empty() && r.camera.size_given)
        fail_usage("--size does not apply to --camera (the file gives the size)");
      if (!eye.empty()) r.camera.eye = cli::parse_vec3(eye, "--eye");
      if (!target.empty()) r.camera.target = cli::parse_vec3(target, "--target");
      r.camera.up = cli::parse_vec3(up, "--up");
      if (shade == "auto") r.options.shade = ShadeMode::Auto;
      else if (shade == "color") r.options.shade = ShadeMode::Color;
      else if (shade == "intensity") r.options.shade = ShadeMode::Intensity;
      else if (shade == "edl") r.options.shade = ShadeMode::Edl;
      else fail_usage("--shade '" + shade + "' is not auto, color, intensity or edl");
      if (!background.empty()) r.options.shading.background = cli::parse_rgb(background);
      return cli::run_render(r);
    }
    if (*info) return cli::run_info(info_paths);
    if (*convert) {
      const std::string out = conv_args.back();
      conv_args.pop_back();
      return cli::run_convert(conv_args, out, convert_quiet);
    }
    if (*eval) return cli::run_eval(ev);
    if (*bench) {
      set_thread_count(bench_threads);
      if (no_floor_record) bn.floor_record.clear();
      bn.huge_pages = !bench_small_pages;
      bn.filled_depth = !bench_no_depth;
      bn.backend = parse_backend(bench_backend);
      bn.size_given = bench_size->count() > 0;
      return cli::run_bench(bn);
    }
    if (*demo) {
      set_thread_count(demo_threads);
      if (!demo_size.empty()) cli::parse_size(demo_size, d.width, d.height);
      if (d.points < 1 || d.points > 200'000'000) fail_usage("--points must be in 1..200000000");
      d.backend = parse_backend(demo_backend);
      check_backend(d.backend);
      return cli::run_demo(d);
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "Error: %s\n", e.what());
    return int(e.kind());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "Error: out of memory\n");
    return int(ErrorKind::Internal);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "Error: internal: %s\n", e.what());
    return int(ErrorKind::Internal);
  }
  return 0;
}
