#include "commands.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <iostream>
#include <nlohmann/json.hpp>
#include <limits>
#include <sstream>

#include "ssvis/bench.hpp"
#include "ssvis/error.hpp"
#include "ssvis/eval.hpp"
#include "ssvis/io.hpp"
#include "ssvis/scene.hpp"
#include "ssvis/timer.hpp"

namespace ssvis::cli {

void parse_size(const std::string& s, int& w, int& h) {
  const size_t x = s.find_first_of("xX");
  try {
    if (x == std::string::npos) throw std::invalid_argument("");
    size_t a = 0, b = 0;
    w = std::stoi(s.substr(0, x), &a);
    h = std::stoi(s.substr(x + 1), &b);
    if (a != x || b != s.size() - x - 1) throw std::invalid_argument("");
  } catch (const std::exception&) {
    fail_usage("--size '" + s + "' is not WIDTHxHEIGHT (e.g. 1024x1024)");
  }
  if (w < 1 || h < 1 || w > 16384 || h > 16384)
    fail_usage("--size '" + s + "' is outside 1x1 .. 16384x16384");
}

std::vector<double> parse_list(const std::string& s, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t n = 0;
    double v = 0;
    try {
      v = std::stod(item, &n);
    } catch (const std::exception&) {
      n = 0;
    }
    if (n == 0 || n != item.size() || !std::isfinite(v))
      fail_usage(what + " '" + s + "': '" + item + "' is not a number");
    out.push_back(v);
  }
  if (out.empty()) fail_usage(what + " is empty");
  return out;
}

Vec3d parse_vec3(const std::string& s, const std::string& what) {
  auto v = parse_list(s, what);
  if (v.size() != 3) fail_usage(what + " '" + s + "' must be three numbers x,y,z");
  return {v[0], v[1], v[2]};
}

Rgb8 parse_rgb(const std::string& s) {
  auto v = parse_list(s, "--background");
  if (v.size() != 3) fail_usage("--background '" + s + "' must be three numbers R,G,B");
  for (double c : v)
    if (c < 0 || c > 255) fail_usage("--background values must be in 0..255");
  return Rgb8{uint8_t(v[0]), uint8_t(v[1]), uint8_t(v[2])};
}

namespace {

std::string format_param(double p) {
  std::ostringstream o;
  o << p;
  return o.str();
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (size_t i = s.find(from); i != std::string::npos; i = s.find(from, i + to.size()))
    s.replace(i, from.size(), to);
  return s;
}

nlohmann::json stats_json(const RenderStats& s, const RenderOptions& o, const Camera& cam,
                          const std::vector<std::string>& inputs, size_t view,
                          const FrameRenderer& renderer) {
  nlohmann::json j;
  j["backend"] = backend_name(renderer.backend());
  j["device"] = renderer.describe();
  j["input"] = inputs.size() == 1 ? nlohmann::json(inputs[0]) : nlohmann::json(inputs);
  j["view"] = view;
  j["width"] = cam.width;
  j["height"] = cam.height;
  j["method"] = method_name(s.method);
  j["param"] = std::isnan(s.param) ? nlohmann::json(nullptr) : nlohmann::json(s.param);
  j["threshold"] = s.threshold;
  j["e"] = s.e;
  j["options"] = {{"cell", o.density_cell},
                  {"background_sectors", o.fill.background_sectors},
                  {"median", o.median},
                  {"e_cells", o.e_cells},
                  {"max_level", o.max_level},
                  {"fill_levels", o.fill.levels},
                  {"threads", thread_count()}};
  j["points"] = {{"in", s.project.points_in},       {"culled", s.project.culled},
                 {"projected", s.project.projected}, {"pixels", s.project.pixels},
                 {"removed", s.removed},             {"kept", s.kept}};
  j["ms"] = {{"project", s.ms_project}, {"pyramid", s.ms_pyramid},     {"levels", s.ms_levels},
             {"occlusion", s.ms_occlusion}, {"fill", s.ms_fill},       {"shade", s.ms_shade},
             {"total", s.ms_total}};
  j["shaded_in_fill"] = s.shaded_in_fill;  // ms.fill is fill and shade then, ms.shade 0
  j["filled_depth"] = s.filled_depth;
  // The CPU scatter's order (the GL backend's has none).
  if (renderer.backend() == Backend::Cpu) j["scatter"] = s.project.scattered_by_quarters ? "quarters" : "in order";
  return j;
}

void write_json(const std::string& path, const nlohmann::json& j) {
  std::ofstream f(path);
  if (!f) fail_output(path + ": cannot create file");
  f << j.dump(2) << "\n";
  if (!f) fail_output(path + ": write failed");
}

void ensure_parent(const std::string& path) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(parent, ec);
  if (ec) fail_output(path + ": cannot create directory " + parent.string() + ": " + ec.message());
}

// Error(Output) now, before the (possibly long) load and frames, where
// `path` cannot be written: its folder made (as the write would make it),
// the file opened for appending (an existing file's contents untouched) and,
// if it was not there before, removed again.
void check_output(const std::string& path) {
  ensure_parent(path);
  std::error_code ec;
  const bool existed = std::filesystem::exists(path, ec);
  {
    std::ofstream f(path, std::ios::app);
    if (!f) fail_output(path + ": cannot create file");
  }
  if (!existed) std::filesystem::remove(path, ec);
}

RenderStats median_stats(std::vector<RenderStats> runs) {
  RenderStats m = runs.back();
  double RenderStats::*fields[] = {&RenderStats::ms_project, &RenderStats::ms_pyramid,
                                   &RenderStats::ms_levels,  &RenderStats::ms_occlusion,
                                   &RenderStats::ms_fill,    &RenderStats::ms_shade,
                                   &RenderStats::ms_total};
  for (auto f : fields) {
    std::vector<double> v;
    for (const RenderStats& r : runs) v.push_back(r.*f);
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    m.*f = v[v.size() / 2];
  }
  return m;
}

}  // namespace

std::string expand_path(const std::string& pattern, size_t view, double param) {
  return replace_all(replace_all(pattern, "{view}", std::to_string(view)), "{param}",
                     std::isnan(param) ? "none" : format_param(param));
}

int run_render(const RenderArgs& a) {
  // Check every option before the (possibly long) load.
  std::vector<double> params = a.params;
  if (params.empty()) params.push_back(std::numeric_limits<double>::quiet_NaN());
  for (double p : params) {
    RenderOptions o = a.options;
    o.param = p;
    validate(o);
  }
  std::vector<Camera> cams;
  if (!a.camera.camera_file.empty()) {
    if (a.camera.eye || a.camera.target) fail_usage("--camera cannot be combined with --eye/--target");
    cams = read_cameras(a.camera.camera_file);
  }
  if (a.camera.eye.has_value() != a.camera.target.has_value())
    fail_usage("--eye and --target go together");
  if (a.camera.eye)
    cams.push_back(look_at(*a.camera.eye, *a.camera.target, a.camera.up, a.camera.fov,
                           a.camera.width, a.camera.height));

  struct Out {
    const std::string* path;
    const char* flag;
  };
  const Out outs[] = {{&a.color, "--color"}, {&a.depth, "--depth"}, {&a.point_depth, "--point-depth"},
                      {&a.mask, "--mask"}, {&a.stats, "--stats"}};
  bool any_output = false;
  for (const Out& o : outs) {
    if (o.path->empty()) continue;
    any_output = true;
    const size_t nviews = cams.empty() ? 1 : cams.size();
    if (nviews > 1 && o.path->find("{view}") == std::string::npos)
      fail_usage(std::string(o.flag) + " '" + *o.path + "': " + std::to_string(nviews) + " views need {view} in the path");
    if (params.size() > 1 && o.path->find("{param}") == std::string::npos)
      fail_usage(std::string(o.flag) + " '" + *o.path + "': several --param values need {param} in the path");
  }
  if (!any_output && !a.quiet)
    std::cerr << "note: no output requested (--color, --depth, --point-depth, --mask, --stats); rendering only\n";
  // The first frame's outputs (where their names do not wait on the
  // default parameter's value), and the camera file, before the load.
  for (const Out& o : outs)
    if (!o.path->empty() && !(std::isnan(params[0]) && o.path->find("{param}") != std::string::npos))
      check_output(expand_path(*o.path, 0, params[0]));
  if (!a.save_camera.empty()) check_output(a.save_camera);

  check_backend(a.backend);  // before the load, too
  Timer load_timer;
  PointCloud cloud = read_clouds(a.inputs);
  // A coherent point order speeds the projection up, but the sort costs
  // about 0.4 s at 10M points: worth it only for long runs. (The 10M-point
  // room along the bench's path: 8.6 ms a frame in its scan order, 6.3
  // sorted, 28.5 shuffled; the sort pays for itself after about 170 frames
  // of a scan's order, 17 of a shuffled one.)
  const size_t frames = std::max<size_t>(1, cams.size()) * params.size() * size_t(std::max(1, a.repeat));
  if (frames >= 64) sort_morton(cloud);
  if (!a.quiet)
    std::cerr << "loaded " << a.inputs[0] << (a.inputs.size() > 1 ? " and " + std::to_string(a.inputs.size() - 1) + " more" : std::string()) << ": " << cloud.size() << " points in "
              << int(load_timer.ms()) << " ms\n";
  if (cams.empty()) cams.push_back(frame_cloud(cloud, a.camera.width, a.camera.height, a.camera.up));
  if (!a.save_camera.empty()) write_cameras(a.save_camera, cams);

  // The context and the upload come before the (possibly long) frames, so
  // a GL backend that cannot start fails at once.
  std::unique_ptr<FrameRenderer> renderer = make_renderer(cloud, a.backend);
  if (!a.quiet && a.backend != Backend::Cpu) std::cerr << "backend " << renderer->describe() << "\n";
  const size_t total = cams.size() * params.size();
  size_t done = 0;
  for (size_t v = 0; v < cams.size(); ++v) {
    for (double p : params) {
      RenderOptions o = a.options;
      o.param = p;
      // The filled depth only where it is written out: without it the fill
      // stores no depth (and the GL backend reads none back).
      o.fill.depth = !a.depth.empty();
      // With --repeat, the frame is rendered again and the stats take the
      // median milliseconds of each stage (the first frame pays for
      // allocating the buffers).
      std::vector<RenderStats> runs;
      const Frame* fp = nullptr;
      for (int k = 0; k < std::max(1, a.repeat); ++k) {
        fp = &renderer->render(cams[v], o);
        runs.push_back(renderer->stats());
      }
      const Frame& f = *fp;
      const RenderStats st = median_stats(runs);
      auto path = [&](const std::string& pat) {
        std::string s = expand_path(pat, v, st.param);
        ensure_parent(s);
        return s;
      };
      if (!a.color.empty()) write_png(path(a.color), f.color);
      if (!a.depth.empty()) write_pfm(path(a.depth), f.depth);
      if (!a.point_depth.empty()) write_pfm(path(a.point_depth), f.point_depth);
      if (!a.mask.empty()) write_png(path(a.mask), f.mask);
      if (!a.stats.empty()) write_json(path(a.stats), stats_json(st, o, cams[v], a.inputs, v, *renderer));
      ++done;
      if (!a.quiet) {
        std::fprintf(stderr, "[%zu/%zu] view %zu %s param %s: %zu points, %zu removed, %.1f ms\n",
                     done, total, v, method_name(st.method),
                     std::isnan(st.param) ? "-" : format_param(st.param).c_str(),
                     st.project.projected, st.removed, st.ms_total);
      }
    }
  }
  return 0;
}

int run_info(const std::vector<std::string>& paths) {
  Timer t;
  PointCloud c = read_clouds(paths);
  const double ms = t.ms();
  const Bounds b = c.bounds();
  if (paths.size() == 1)
    std::printf("file:       %s\n", paths[0].c_str());
  else
    std::printf("files:      %zu, merged\n", paths.size());
  std::printf("points:     %zu\n", c.size());
  std::printf("attributes: xyz%s%s\n", c.has_color() ? " rgb" : "", c.has_intensity() ? " intensity" : "");
  std::printf("bounds min: %.6f %.6f %.6f\n", b.min[0], b.min[1], b.min[2]);
  std::printf("bounds max: %.6f %.6f %.6f\n", b.max[0], b.max[1], b.max[2]);
  std::printf("size:       %.6f %.6f %.6f\n", b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]);
  std::printf("offset:     %.3f %.3f %.3f (positions are stored as float relative to it)\n",
              c.offset[0], c.offset[1], c.offset[2]);
  if (c.has_intensity()) {
    auto [lo, hi] = std::minmax_element(c.intensity.begin(), c.intensity.end());
    std::printf("intensity:  %g .. %g\n", double(*lo), double(*hi));
  }
  std::printf("memory:     %.1f MiB\n",
              double(c.positions.size() * sizeof(Vec3f) + c.colors.size() * 4 + c.intensity.size() * 4) / (1 << 20));
  std::printf("load time:  %.0f ms\n", ms);
  return 0;
}

int run_convert(const std::vector<std::string>& in, const std::string& out, bool quiet) {
  std::string ext = std::filesystem::path(out).extension().string();
  for (char& ch : ext) ch = char(std::tolower(static_cast<unsigned char>(ch)));
  if (ext != ".ply") fail_usage("convert writes PLY only: '" + out + "' does not end in .ply");
  check_output(out);  // before the read (its folder made)
  PointCloud c = read_clouds(in);
  write_ply(out, c);
  if (!quiet) std::fprintf(stderr, "wrote %s: %zu points\n", out.c_str(), c.size());
  return 0;
}

int run_demo(const DemoArgs& a) {
  std::error_code ec;
  std::filesystem::create_directories(a.out, ec);
  if (ec) fail_output(a.out + ": cannot create directory: " + ec.message());
  if (!a.save_cloud.empty()) check_output(a.save_cloud);  // before the scan
  Timer t;
  const Scene scene = make_indoor_scene();
  ScanOptions so;
  so.points = a.points;
  so.seed = a.seed;
  const PointCloud cloud = scan_scene(scene, so);  // scan order is coherent already
  std::printf("scanned the built-in room: %zu points in %.0f ms\n", cloud.size(), t.ms());
  if (!a.save_cloud.empty()) write_ply(a.save_cloud, cloud);

  const Method methods[] = {Method::None, Method::Fixed, Method::Depth, Method::Density};
  std::unique_ptr<FrameRenderer> renderer = make_renderer(cloud, a.backend);
  std::printf("backend: %s\n", renderer->describe().c_str());
  Image<uint32_t> winners;  // each pixel's point, to score against the truth
  // Side by side: rows = views, columns = methods, at half size.
  const int hw = std::max(1, a.width / 2), hh = std::max(1, a.height / 2);
  Image<Rgb8> side(hw * 4, hh * 2);
  std::printf("\n%-5s %-8s %8s %9s %9s %12s %12s %9s\n", "view", "method", "param", "pixels",
              "removed", "see-through", "wrong-remove", "ms");
  int row = 0;
  for (char view : {'A', 'B'}) {
    const Camera cam = demo_view(view, a.width, a.height);
    write_cameras(a.out + "/camera_" + view + ".json", {cam});
    const std::vector<uint8_t> truth = true_occluded(scene, cloud, cam);
    int col = 0;
    for (Method m : methods) {
      RenderOptions o;
      o.method = m;
      o.winners = true;  // scored point by point below
      const Frame& f = renderer->render(cam, o);
      const RenderStats& st = renderer->stats();
      const std::string base = a.out + "/" + view + "_" + method_name(m);
      write_png(base + ".png", f.color);
      write_png(base + "_mask.png", f.mask);
      write_pfm(base + "_depth.pfm", f.depth);
      // Against the scene's true surfaces: occluded points kept (see-through)
      // and visible points removed.
      size_t occluded = 0, see_through = 0, wrong = 0;
      renderer->read_winners(winners);
      const auto& idx = winners.data;
      for (size_t i = 0; i < idx.size(); ++i) {
        if (idx[i] == kNoPoint) continue;
        const bool occ = truth[idx[i]] != 0;
        occluded += occ;
        if (occ && f.mask.data[i] == kMaskKept) ++see_through;
        if (!occ && f.mask.data[i] == kMaskRemoved) ++wrong;
      }
      std::printf("%-5c %-8s %8s %9zu %9zu %11.1f%% %11.2f%% %9.1f\n", view, method_name(m),
                  std::isnan(st.param) ? "-" : format_param(st.param).c_str(), st.project.pixels,
                  st.removed, occluded ? 100.0 * double(see_through) / double(occluded) : 0.0,
                  100.0 * double(wrong) / double(std::max<size_t>(1, st.project.pixels - occluded)),
                  st.ms_total);
      for (int y = 0; y < hh; ++y)
        for (int x = 0; x < hw; ++x) {
          // 2x2 box filter down to half size.
          int acc[3] = {0, 0, 0}, n = 0;
          for (int dy = 0; dy < 2; ++dy)
            for (int dx = 0; dx < 2; ++dx) {
              const int sx = std::min(f.color.width - 1, 2 * x + dx), sy = std::min(f.color.height - 1, 2 * y + dy);
              const Rgb8 c = f.color.at(sx, sy);
              acc[0] += c.r, acc[1] += c.g, acc[2] += c.b, ++n;
            }
          side.at(col * hw + x, row * hh + y) = Rgb8{uint8_t(acc[0] / n), uint8_t(acc[1] / n), uint8_t(acc[2] / n)};
        }
      ++col;
    }
    ++row;
  }
  write_png(a.out + "/side_by_side.png", side);
  std::printf("\nsee-through: truly occluded points left visible, as a share of the occluded\n"
              "points that won a pixel; wrong-remove: visible points removed, as a share of\n"
              "the visible ones. Images in %s/ (side_by_side.png: rows A, B; columns\n"
              "none, fixed, depth, density).\n", a.out.c_str());
  return 0;
}

int run_eval(const EvalArgs& a) {
  EvalOptions o;
  o.out = a.out;
  o.quick = a.quick;
  o.high_points = a.points;
  o.timing_frames = a.frames;
  o.plots = !a.no_plots;
  o.seed = a.seed;
  o.e_cells = a.e_cells;
  if (!a.size.empty()) parse_size(a.size, o.width, o.height);
  Timer t;
  if (!a.quiet)
    o.progress = [&t](const std::string& s) { std::fprintf(stderr, "[%6.1f s] %s\n", t.ms() / 1000, s.c_str()); };
  const EvalResult r = run_eval(o);
  std::printf("%s\n", r.report_path.c_str());
  return 0;
}

std::string BenchArgs::default_floor_record() {
  const char* xdg = std::getenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  if (xdg && *xdg) return std::string(xdg) + "/ssvis/bench_floors.json";
  if (home && *home) return std::string(home) + "/.cache/ssvis/bench_floors.json";
  return "";
}

namespace {

// The CPU's model name (/proc/cpuinfo), "unknown CPU" where it cannot be read.
std::string cpu_model() {
  std::ifstream f("/proc/cpuinfo");
  for (std::string line; std::getline(f, line);)
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) return line.substr(line.find_first_not_of(" \t", colon + 1));
    }
  return "unknown CPU";
}

// The best stream floor read on this machine for one stream (the record's
// key: the backend's device, the CPU, the bytes streamed), kept between
// runs. The VM's memory runs at half speed for minutes at a time, steadily,
// so a run's own floor can make the floor targets look met (0.89 x and 2.1
// x, printed "met", against 1.62 x and 4.0 x at the best floor).
struct FloorRecord {
  std::string path, key;
  double best_ms = 0;    // the record's, 0 when it has none for the key
  std::string best_date;
  bool readable = true;  // false: a file that is not a record, left alone
  nlohmann::json all = nlohmann::json::object();
};

FloorRecord read_floor_record(const std::string& path, const std::string& key) {
  FloorRecord r;
  r.path = path, r.key = key;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return r;
  try {
    r.all = nlohmann::json::parse(std::ifstream(path));
    if (!r.all.is_object()) throw std::runtime_error("not a JSON object");
    if (r.all.contains("floors") && !r.all["floors"].is_object()) throw std::runtime_error("its floors are not an object");
    if (r.all.contains("floors") && r.all["floors"].contains(key)) {
      const auto& e = r.all["floors"][key];
      r.best_ms = e.at("stream_ms").get<double>();
      r.best_date = e.value("date", "");
      if (!(r.best_ms > 0)) throw std::runtime_error("stream_ms is not a positive number");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "warning: %s is not a floor record (%s): not used, left as it is\n", path.c_str(), e.what());
    r = FloorRecord{};
    r.path = path, r.key = key, r.readable = false;
  }
  return r;
}

// This run's floor `ms` into the record where it is the better (written to
// a file beside it, then renamed over it). A failure is a warning, not an
// error: the run goes on. Returns whether the file holds `ms` now (false
// for a file that is not a record, or one that cannot be written).
bool update_floor_record(FloorRecord& r, double ms) {
  if (!r.readable) return false;
  if (r.best_ms > 0 && r.best_ms <= ms) return r.best_ms == ms;
  const std::time_t now = std::time(nullptr);
  char date[16];
  std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
  r.all["floors"][r.key] = {{"stream_ms", ms}, {"date", date}};
  const std::string tmp = r.path + ".tmp";
  std::error_code ec;
  try {
    ensure_parent(r.path);
    write_json(tmp, r.all);
    std::filesystem::rename(tmp, r.path, ec);
  } catch (const Error&) {
    ec = std::make_error_code(std::errc::io_error);
  }
  if (ec) {
    std::filesystem::remove(tmp, ec);
    std::fprintf(stderr, "warning: %s: cannot write the floor record\n", r.path.c_str());
    return false;
  }
  return true;
}

// An earlier run's JSON (--compare): each method's stage medians and its
// frame and projection over that run's floor. Throws Error(Input) for a
// file that is not one.
struct EarlierRun {
  std::string source, device;
  int width = 0, height = 0;
  struct Method {
    std::string name;
    std::map<std::string, double> ms;  // stage -> median
    double project_over_floor = 0, frame_over_floor = 0;
  };
  std::vector<Method> methods;
};

// A bench method's stages in the table's order: the JSON's key (under
// "ms"), the table's label (the fill's "fill+shade" where the fill shaded,
// and then none for the shade), the spread, and whether the stage's floor
// is the stream's (else the frame buffers').
struct BenchStage {
  const char* key;
  const char* label;
  const Spread* spread;
  bool stream_floor;
};
std::array<BenchStage, 7> bench_stages(const BenchMethod& m) {
  const bool one = m.shaded_in_fill;  // shaded row by row within the fill: one row for both stages
  return {{{"project", "project", &m.project, true},
           {"pyramid", "pyramid", &m.pyramid, false},
           {"levels", "levels", &m.levels, false},
           {"occlusion", "occlusion", &m.occlusion, false},
           {"fill", one ? "fill+shade" : "fill", &m.fill, false},
           {"shade", one ? nullptr : "shade", &m.shade, false},
           {"total", "frame", &m.total, true}}};
}

EarlierRun read_earlier_run(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail_input(path + ": cannot open (--compare)");
  EarlierRun e;
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    e.source = j.at("source").get<std::string>();
    e.device = j.at("device").get<std::string>();
    e.width = j.at("width").get<int>();
    e.height = j.at("height").get<int>();
    for (const auto& m : j.at("methods")) {
      EarlierRun::Method em;
      em.name = m.at("method").get<std::string>();
      for (const auto& [stage, s] : m.at("ms").items()) em.ms[stage] = s.at("median").get<double>();
      em.project_over_floor = m.at("project_over_floor").get<double>();
      em.frame_over_floor = m.at("frame_over_projection_floor").get<double>();
      e.methods.push_back(em);
    }
  } catch (const nlohmann::json::exception& x) {
    fail_input(path + ": not the JSON of `ssvis bench --json` (" + x.what() + ")");
  }
  return e;
}

}  // namespace

int run_bench(const BenchArgs& a) {
  BenchOptions o;
  parse_size(a.size, o.width, o.height);
  o.frames = a.frames;
  o.backend = a.backend;
  o.huge_pages = a.huge_pages;
  o.filled_depth = a.filled_depth;
  o.methods.clear();
  std::stringstream ms(a.methods);
  for (std::string m; std::getline(ms, m, ',');) o.methods.push_back(parse_method(m));
  if (o.methods.empty()) fail_usage("--methods is empty");
  check_backend(a.backend);
  if (!a.camera.empty()) {
    if (a.size_given) fail_usage("--size does not apply to --camera (the file gives the size)");
    o.cameras = read_cameras(a.camera);  // (at least one, or an error)
    o.width = o.cameras[0].width, o.height = o.cameras[0].height;  // (the file gives the size)
    check_bench_cameras(o, a.camera);  // before the load
  }
  if (!a.json.empty()) check_output(a.json);  // before the scene and the frames
  const EarlierRun earlier = a.compare.empty() ? EarlierRun{} : read_earlier_run(a.compare);
  PointCloud cloud;
  std::string source;
  Timer t;
  if (a.inputs.empty()) {
    ScanOptions so;
    so.points = a.points;
    cloud = scan_scene(make_indoor_scene(), so);
    source = "built-in room, " + std::to_string(a.points) + " points";
    o.room_path = true;
  } else {
    cloud = read_clouds(a.inputs);
    source = a.inputs[0] + (a.inputs.size() > 1 ? " and " + std::to_string(a.inputs.size() - 1) + " more" : "");
    o.room_path = false;
  }
  sort_morton(cloud);
  if (!a.quiet) {
    // The path, when it comes from --camera.
    const size_t n = o.cameras.size();
    const std::string path = a.camera.empty() ? ""
                             : n == 1          ? "; the view of " + a.camera
                             : n <= size_t(o.frames)
                                 ? "; the " + std::to_string(n) + " views of " + a.camera + " in turn"
                                 : "; the first " + std::to_string(o.frames) + " of the " + std::to_string(n) +
                                       " views of " + a.camera;
    std::fprintf(stderr, "%s: ready in %.0f ms; %d frames per method at %dx%d%s\n", source.c_str(), t.ms(),
                 o.frames, o.width, o.height, path.c_str());
  }
  // A line after a view (every method drawn) once progress_s have passed
  // since the last (the GL backend in software takes about half a second a frame).
  const Timer run;
  double said = 0;
  if (!a.quiet)
    o.on_frame = [&](int view, Method m, const RenderStats&) {
      if (m != o.methods.back() || run.ms() / 1000 - said < a.progress_s) return;
      said = run.ms() / 1000;
      std::fprintf(stderr, "[%6.1f s] view %d of %d drawn with every method\n", said, view + 1, o.frames);
    };
  const BenchResult r = ssvis::run_bench(cloud, o);
  const BenchFloors& f = r.floors;
  std::printf("backend: %s\n", r.device.c_str());
  if (std::any_of(r.methods.begin(), r.methods.end(), [](const BenchMethod& m) { return !m.filled_depth; }))
    std::printf("frames: without the filled depth (--no-depth), as render draws them without --depth\n");
  if (r.huge_pages_asked)
    std::printf(r.huge_pages ? "points: 2 MiB pages granted (%.2f s)\n"
                             : "points: 2 MiB pages refused for some; they stay in 4 KiB pages (%.2f s; see "
                               "/sys/kernel/mm/transparent_hugepage)\n",
                r.huge_pages_s);
  std::printf("floors: stream the points %.2f ms (%.0f MB, %.1f GB/s); touch the frame buffers %.2f ms (%.0f MB)\n",
              f.stream_ms, f.stream_bytes / 1e6, f.stream_bytes / 1e6 / f.stream_ms, f.framebuffer_ms,
              f.framebuffer_bytes / 1e6);
  // The stream floor before and after the frames: one that moved says the
  // machine's speed drifted during the run.
  const double moved = f.stream_ms > 0 ? std::max(f.stream_ms_before, f.stream_ms_after) / f.stream_ms : 1.0;
  const bool unsteady = moved > 1.10;
  std::printf("        the stream's best before the frames %.2f ms, after them %.2f ms\n", f.stream_ms_before,
              f.stream_ms_after);
  if (unsteady)
    std::printf("warning: the stream floor moved %.0f%% during the run (the machine's speed drifted): the\n"
                "         ratios to it are uncertain; rerun to judge the floor targets\n",
                (moved - 1) * 100);
  // The best floor this machine has read for this stream: the targets' floor.
  FloorRecord record;
  double best = f.stream_ms;
  if (!a.floor_record.empty()) {
    record = read_floor_record(a.floor_record,
                               r.device + " | " + cpu_model() + " | " + std::to_string(int64_t(f.stream_bytes)) + " bytes");
    if (record.best_ms > 0 && record.best_ms < f.stream_ms) {
      best = record.best_ms;
      std::printf("        the best this machine has read: %.2f ms (%s; this run's is %.0f%% slower);\n"
                  "        the floor targets are judged against it (record: %s)\n",
                  best, record.best_date.c_str(), (f.stream_ms / best - 1) * 100, a.floor_record.c_str());
    } else if (record.readable) {
      // (Said after the write: a record that cannot be written is warned of instead.)
      const bool kept = update_floor_record(record, f.stream_ms);
      std::printf("        this run's is the best this machine has read%s\n",
                  kept ? (" (kept in " + a.floor_record + ")").c_str() : "");
    }
  }
  std::printf("\n");
  if (f.thread_stream_ms.size() > 1) {
    const auto [lo, hi] = std::minmax_element(f.thread_stream_ms.begin(), f.thread_stream_ms.end());
    std::printf("threads: each one's share of the stream");
    for (double ms : f.thread_stream_ms) std::printf(" %.2f", ms);
    std::printf(" ms (slowest / fastest %.2f)\n", *hi / *lo);
    if (*hi > 1.25 * *lo)
      std::printf("warning: the threads run at unequal speeds (another tenant on a core?); stages split\n"
                  "         evenly wait for the slowest, so compare runs only with like spreads\n");
    std::printf("\n");
  }
  std::printf("%-8s %-10s %9s %9s %9s %8s\n", "method", "stage", "median", "p10", "p90", "x floor");
  for (const BenchMethod& m : r.methods) {
    for (const BenchStage& st : bench_stages(m))
      if (st.label)
        std::printf("%-8s %-10s %9.2f %9.2f %9.2f %8.2f\n", method_name(m.method), st.label, st.spread->median,
                    st.spread->p10, st.spread->p90,
                    st.spread->median / (st.stream_floor ? f.stream_ms : f.framebuffer_ms));
    std::printf("%-8s %.1f frames/s, %.0f Mpoints/s\n\n", method_name(m.method), m.fps, m.points_per_s / 1e6);
  }
  std::printf("x floor: project and frame against streaming the points once; image stages against\n"
              "touching the frame buffers once.\n");
  if (r.frame_state_mib > 0)
    std::printf("memory: the points %.0f MiB; the renderer and its frame state %.0f MiB more (resident)\n",
                r.points_mib, r.frame_state_mib);
  if (r.buffers_mib > 0) std::printf("        the renderer's buffers: %.1f MiB\n", r.buffers_mib);
  const BenchMethod* dn = nullptr;
  const BenchMethod* dp = nullptr;
  for (const BenchMethod& m : r.methods) {
    if (m.method == Method::Density) dn = &m;
    if (m.method == Method::Depth) dp = &m;
  }
  if (dn && dp) std::printf("density / depth frame time: %.3f\n", dn->total.median / dp->total.median);
  // The CPU issue's targets, for the density rule (or the last method run).
  if (r.backend == Backend::Cpu && !r.methods.empty()) {
    const BenchMethod& m = dn ? *dn : r.methods.back();
    auto verdict = [](bool ok) { return ok ? "met" : "not met"; };
    std::printf("\ntargets (%s; set for 10M points at 1024x1024 on 2 cores):\n", method_name(m.method));
    if (dn && dp) {
      const double ratio = dn->total.median / dp->total.median;
      std::printf("  density / depth <= 1.05:             %.3f  %s\n", ratio, verdict(ratio <= 1.05));
    }
    const double proj = m.project.median / best, frame = m.total.median / best;
    const char* drift = unsteady ? " (floor unsteady: see above)" : "";
    if (best < f.stream_ms)
      std::printf("  (against the best stream floor, %.2f ms; against this run's: projection %.2f x, frame %.2f x)\n",
                  best, m.project.median / f.stream_ms, m.total.median / f.stream_ms);
    std::printf("  projection <= 1.5 x stream floor:    %.2f  %s%s\n", proj, verdict(proj <= 1.5), drift);
    std::printf("  frame <= 3 x projection floor:       %.2f  %s%s\n", frame, verdict(frame <= 3), drift);
    if (r.buffers_mib > 0)
      std::printf("  frame state <= 64 MiB:               %.1f MiB  %s\n", r.buffers_mib,
                  verdict(r.buffers_mib <= 64));
  }
  if (!a.compare.empty()) {
    // Each stage's median against the earlier run's, and the frame and
    // projection over each run's own floor (the ratios compare across
    // machines; the times only on one).
    std::printf("\ncompared with %s (%s; %s; %dx%d):\n", a.compare.c_str(), earlier.source.c_str(),
                earlier.device.c_str(), earlier.width, earlier.height);
    if (earlier.width != r.width || earlier.height != r.height)
      std::printf("warning: that run's frames were %dx%d, these %dx%d\n", earlier.width, earlier.height, r.width,
                  r.height);
    std::printf("%-8s %-10s %9s %9s %8s\n", "method", "stage", "before", "now", "change");
    for (const BenchMethod& m : r.methods) {
      const auto it = std::find_if(earlier.methods.begin(), earlier.methods.end(),
                                   [&](const EarlierRun::Method& e) { return e.name == method_name(m.method); });
      if (it == earlier.methods.end()) {
        std::printf("%-8s (not in that run)\n", method_name(m.method));
        continue;
      }
      for (const BenchStage& st : bench_stages(m)) {
        const auto old = it->ms.find(st.key);
        const double now = st.spread->median;
        if (old == it->ms.end() || (old->second == 0 && now == 0)) continue;  // a stage neither ran
        const double change = old->second > 0 ? 100 * (now / old->second - 1) : 0;
        std::printf("%-8s %-10s %9.2f %9.2f %+7.1f%%\n", method_name(m.method), st.label ? st.label : st.key,
                    old->second, now, change);
      }
      std::printf("%-8s x floor: projection %.2f -> %.2f, frame %.2f -> %.2f\n", method_name(m.method),
                  it->project_over_floor, m.project.median / f.stream_ms, it->frame_over_floor,
                  m.total.median / f.stream_ms);
    }
  }
  if (!a.json.empty()) {
    nlohmann::json j;
    j["source"] = source;
    j["path"] = a.camera.empty() ? (o.room_path ? "built-in room" : "orbit") : a.camera;
    j["points"] = r.points;
    j["width"] = r.width;
    j["height"] = r.height;
    j["frames"] = r.frames;
    j["threads"] = r.threads;
    j["backend"] = backend_name(r.backend);
    j["memory_mib"] = {{"points", r.points_mib}, {"frame_state", r.frame_state_mib}, {"buffers", r.buffers_mib}};
    if (r.huge_pages_asked) j["huge_pages"] = {{"points", r.huge_pages}, {"seconds", r.huge_pages_s}};
    j["device"] = r.device;
    j["floors"] = {{"stream_ms", f.stream_ms}, {"stream_bytes", f.stream_bytes},
                   {"framebuffer_ms", f.framebuffer_ms}, {"framebuffer_bytes", f.framebuffer_bytes},
                   {"thread_stream_ms", f.thread_stream_ms}, {"stream_ms_before", f.stream_ms_before},
                   {"stream_ms_after", f.stream_ms_after}, {"best_stream_ms", best},
                   {"best_stream_recorded", best < f.stream_ms}};
    j["methods"] = nlohmann::json::array();
    for (const BenchMethod& m : r.methods) {
      nlohmann::json ms = nlohmann::json::object();
      for (const BenchStage& st : bench_stages(m))
        ms[st.key] = {{"median", st.spread->median}, {"p10", st.spread->p10}, {"p90", st.spread->p90}};
      j["methods"].push_back({{"method", method_name(m.method)},
                              {"fps", m.fps},
                              {"points_per_s", m.points_per_s},
                              {"ms", ms},
                              {"shaded_in_fill", m.shaded_in_fill},
                              {"filled_depth", m.filled_depth},
                              {"scattered_by_quarters", m.scattered_by_quarters},
                              {"frame_ms", m.frame_ms},
                              {"project_over_floor", m.project.median / f.stream_ms},
                              {"frame_over_projection_floor", m.total.median / f.stream_ms},
                              {"project_over_best_floor", m.project.median / best},
                              {"frame_over_best_floor", m.total.median / best}});
    }
    write_json(a.json, j);  // (its folder made by check_output, above)
  }
  return 0;
}

}  // namespace ssvis::cli
