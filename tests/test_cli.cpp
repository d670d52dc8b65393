// End-to-end: the ssvis executable on a generated scene.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <nlohmann/json.hpp>

#include "helpers.hpp"
#include "ssvis/defaults.hpp"
#include "ssvis/io.hpp"
#include "ssvis/scene.hpp"

using namespace ssvis;
using ssvis::test::read_file;
using ssvis::test::temp_dir;
using ssvis::test::write_file;

namespace {

struct CliRun {
  int code = -1;
  std::string out;  // stdout and stderr together
};

// Runs the CLI with `args`, after `env` (VAR=value assignments) when given.
CliRun run(const std::string& args, const std::string& env = "") {
  static int n = 0;
  const std::string log = std::filesystem::temp_directory_path() / ("ssvis_cli_" + std::to_string(::getpid()) + "_" + std::to_string(n++) + ".log");
  // The bench's floor record goes to a folder of the tests' own, not the
  // user's ~/.cache.
  static const std::string cache = std::filesystem::temp_directory_path() / ("ssvis_cli_cache_" + std::to_string(::getpid()));
  const int s = std::system(("XDG_CACHE_HOME=" + cache + " " + env + std::string(SSVIS_CLI) + " " + args + " > " + log +
                             " 2>&1").c_str());
  CliRun r;
  r.code = WIFEXITED(s) ? WEXITSTATUS(s) : -1;
  r.out = read_file(log);
  std::filesystem::remove(log);
  return r;
}

// The generated scene as a PLY file and the demo's view A as a camera file,
// made once for all tests.
struct Fixture {
  std::string dir, cloud, camera;
  Scene scene = make_indoor_scene();
  Camera cam = demo_view('A', 192, 160);
  Fixture() {
    dir = temp_dir("cli");
    cloud = dir + "/room.ply";
    camera = dir + "/view.json";
    ScanOptions so;
    so.points = 150000;
    write_ply(cloud, scan_scene(scene, so));
    write_cameras(camera, {cam});
  }
};

const Fixture& fx() {
  static const Fixture f;
  return f;
}

}  // namespace

TEST(Cli, RenderWritesEveryOutputWithTheRightSizeAndCodes) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/r1";
  const CliRun r = run("render " + f.cloud + " --camera " + f.camera + " --method density --color " + o +
                    "/c.png --depth " + o + "/d.pfm --point-depth " + o + "/p.pfm --mask " + o +
                    "/m.png --stats " + o + "/s.json");
  ASSERT_EQ(r.code, 0) << r.out;
  const Image<Rgb8> color = read_png_rgb(o + "/c.png");
  EXPECT_EQ(color.width, 192);
  EXPECT_EQ(color.height, 160);
  const Image<float> depth = read_pfm(o + "/d.pfm"), pdepth = read_pfm(o + "/p.pfm");
  EXPECT_EQ(depth.width, 192);
  EXPECT_EQ(pdepth.height, 160);
  const Image<Rgb8> mask = read_png_rgb(o + "/m.png");
  size_t codes[3] = {0, 0, 0};
  for (size_t i = 0; i < mask.size(); ++i) {
    const uint8_t m = mask.data[i].r;
    ASSERT_TRUE(m == 0 || m == 128 || m == 255) << "mask value " << int(m);
    codes[m == 0 ? 0 : m == 128 ? 1 : 2]++;
    // The mask agrees with the point depth: 0 exactly where there is no point.
    ASSERT_EQ(m == 0, pdepth.data[i] == 0.0f) << "pixel " << i;
    // The room is closed: the fill reaches every pixel.
    ASSERT_GT(depth.data[i], 0.0f) << "pixel " << i;
  }
  EXPECT_GT(codes[1], 0u);
  EXPECT_GT(codes[2], codes[1]);
  const auto s = nlohmann::json::parse(read_file(o + "/s.json"));
  EXPECT_EQ(s["method"], "density");
  EXPECT_EQ(s["param"], kDefaultDensityP);
  EXPECT_EQ(s["threshold"], kDefaultThreshold);
  EXPECT_EQ(s["e"], kDefaultFrontE);
  EXPECT_EQ(s["points"]["in"], 150000);
  EXPECT_EQ(s["points"]["removed"], codes[1]);
  EXPECT_EQ(s["points"]["in"].get<size_t>(), s["points"]["culled"].get<size_t>() + s["points"]["projected"].get<size_t>());
  for (const char* k : {"project", "pyramid", "levels", "occlusion", "fill", "shade", "total"})
    EXPECT_TRUE(s["ms"][k].is_number()) << k;
  EXPECT_EQ(s["scatter"], "in order");  // a first frame
  EXPECT_TRUE(s["filled_depth"].get<bool>());  // --depth asked for it
}

TEST(Cli, DensityRemovesMostSeeThroughPointsAndNoneRemovesNone) {
  // Truth per pixel from the CLI's own outputs: the point depth against the
  // scene's true surface along the pixel's centre ray. A point is clearly
  // see-through when it lies 5 cm (or 2%) behind the true surface.
  const Fixture& f = fx();
  const std::string o = f.dir + "/r2";
  for (const char* m : {"none", "density"}) {
    const CliRun r = run("render " + f.cloud + " --camera " + f.camera + " --method " + m + " --point-depth " + o +
                      "/p.pfm --mask " + o + "/" + m + ".png -q");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const Image<float> pd = read_pfm(o + "/p.pfm");
  const Image<Rgb8> none = read_png_rgb(o + "/none.png"), dens = read_png_rgb(o + "/density.png");
  const Camera& c = f.cam;
  const Vec3d eye = c.eye();
  const Mat4d& w2c = c.world_to_camera;
  size_t see = 0, see_kept_none = 0, see_kept_density = 0, removed_none = 0;
  for (int y = 0; y < c.height; ++y)
    for (int x = 0; x < c.width; ++x) {
      const float zp = pd.at(x, y);
      if (zp == 0) continue;
      const double dc[3] = {(x + 0.5 - c.cx) / c.fx, (y + 0.5 - c.cy) / c.fy, 1.0};
      Vec3d dw{};  // camera ray in world coordinates: R^T dc
      for (int k = 0; k < 3; ++k) dw[size_t(k)] = w2c[k] * dc[0] + w2c[4 + k] * dc[1] + w2c[8 + k] * dc[2];
      const double len = std::sqrt(dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2]);
      const double t = f.scene.raycast(eye, {dw[0] / len, dw[1] / len, dw[2] / len});
      const double zm = t / len;  // view-space depth of the true surface
      removed_none += none.at(x, y).r == 128;
      if (zp - zm > std::max(0.05, 0.02 * zm)) {
        ++see;
        see_kept_none += none.at(x, y).r == 255;
        see_kept_density += dens.at(x, y).r == 255;
      }
    }
  ASSERT_GT(see, 200u) << "the view must show see-through points";
  EXPECT_EQ(removed_none, 0u);
  EXPECT_EQ(see_kept_none, see);
  EXPECT_LT(double(see_kept_density), 0.25 * double(see))
      << see_kept_density << " of " << see << " see-through points kept";
}

TEST(Cli, ManyViewsAndParamsInOneCall) {
  const Fixture& f = fx();
  write_cameras(f.dir + "/traj.json", {f.cam, demo_view('B', 64, 48)});
  const std::string o = f.dir + "/r3";
  const CliRun r = run("render " + f.cloud + " --camera " + f.dir + "/traj.json --method depth --param 300,600 --color " +
                    o + "/v{view}_p{param}.png --stats " + o + "/v{view}_p{param}.json");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* v : {"0", "1"})
    for (const char* p : {"300", "600"}) {
      const std::string base = o + "/v" + v + "_p" + p;
      ASSERT_TRUE(std::filesystem::exists(base + ".png")) << base;
      const auto s = nlohmann::json::parse(read_file(base + ".json"));
      EXPECT_EQ(s["param"], std::stod(p));
      EXPECT_EQ(s["width"], std::string(v) == "0" ? 192 : 64);
      EXPECT_FALSE(s["filled_depth"].get<bool>());  // no --depth: the fill stores none
    }
  // Several views without {view} would overwrite: a usage error before work.
  EXPECT_EQ(run("render " + f.cloud + " --camera " + f.dir + "/traj.json --color " + o + "/x.png").code, 2);
}

TEST(Cli, EyeTargetAndDefaultCamera) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/r4";
  CliRun r = run("render " + f.cloud + " --eye 1,1,1.6 --target 4,3,0.8 --fov 70 --size 80x60 --color " + o + "/e.png -q");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_png_rgb(o + "/e.png").width, 80);
  r = run("render " + f.cloud + " --size 50x40 --shade edl --mask " + o + "/d.png --save-camera " + o + "/cam.json -q");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_png_rgb(o + "/d.png").height, 40);
  EXPECT_EQ(read_cameras(o + "/cam.json")[0].width, 50);
}

TEST(Cli, FillBackgroundAndRepeat) {
  // A 1 m square of points in front of an empty background: by default the
  // image corners stay background (depth 0); --fill-background 0 fills them.
  const Fixture& f = fx();
  std::string xyz;
  for (int i = 0; i < 60; ++i)
    for (int j = 0; j < 60; ++j) xyz += std::to_string(i / 60.0) + " " + std::to_string(j / 60.0) + " 0\n";
  write_file(f.dir + "/square.xyz", xyz);
  const std::string o = f.dir + "/r5";
  const std::string cam = " --eye 0.5,0.5,3 --target 0.5,0.5,0 --up 0,1,0 --fov 60 --size 64x64 -q";
  ASSERT_EQ(run("render " + f.dir + "/square.xyz" + cam + " --depth " + o + "/bg.pfm --repeat 3 --stats " + o + "/s.json").code, 0);
  ASSERT_EQ(run("render " + f.dir + "/square.xyz" + cam + " --depth " + o + "/all.pfm --fill-background 0").code, 0);
  const Image<float> bg = read_pfm(o + "/bg.pfm"), all = read_pfm(o + "/all.pfm");
  EXPECT_NEAR(bg.at(32, 32), 3.0f, 1e-3) << "the square is 3 m away";
  EXPECT_EQ(bg.at(1, 1), 0.0f);
  EXPECT_NEAR(all.at(1, 1), 3.0f, 1e-3);
  const auto s = nlohmann::json::parse(read_file(o + "/s.json"));
  EXPECT_GT(s["ms"]["total"].get<double>(), 0.0);
  // About 11 points a pixel on the square: after the first frame the
  // scatter goes round its chunks' quarters (PointImage::ScatterOrder), as
  // the stats of the last of the three frames say; and so does each of the
  // bench's frames of it framed whole at 16x16 (about 14 a pixel).
  EXPECT_EQ(s["scatter"], "quarters");
  ASSERT_EQ(run("bench " + f.dir + "/square.xyz --frames 3 --size 16x16 --methods density -q --no-floor-record --json " + o +
                "/b.json").code, 0);
  const auto b = nlohmann::json::parse(read_file(o + "/b.json"));
  EXPECT_EQ(b["methods"][0]["scattered_by_quarters"], 3);  // (the warm-up frame first, in order)
  EXPECT_EQ(run("render " + f.dir + "/square.xyz" + cam + " --fill-background 9").code, 2);
  EXPECT_EQ(run("render " + f.dir + "/square.xyz" + cam + " --repeat 0").code, 2);
}

TEST(Cli, ExitCodesAndErrors) {
  const Fixture& f = fx();
  CliRun r = run("render " + f.dir + "/missing.ply --color " + f.dir + "/x.png");
  EXPECT_EQ(r.code, 3);
  EXPECT_NE(r.out.find("Error: "), std::string::npos);
  EXPECT_NE(r.out.find("missing.ply"), std::string::npos);
  write_file(f.dir + "/broken.ply", read_file(f.cloud).substr(0, 5000));
  r = run("info " + f.dir + "/broken.ply");
  EXPECT_EQ(r.code, 3);
  EXPECT_NE(r.out.find("byte"), std::string::npos) << r.out;
  EXPECT_EQ(run("render " + f.cloud + " --method magic").code, 2);
  EXPECT_EQ(run("render " + f.cloud + " --threshold -1").code, 2);
  EXPECT_EQ(run("render " + f.cloud + " --method fixed --param 2.5").code, 2);
  EXPECT_EQ(run("render " + f.cloud + " --size 10").code, 2);
  EXPECT_EQ(run("render " + f.cloud + " --eye 1,2 --target 0,0,0").code, 2);
  EXPECT_EQ(run("frobnicate").code, 2);
  EXPECT_EQ(run("render " + f.cloud + " --size 8x8 --color " + f.cloud + "/x.png -q").code, 4)
      << "the parent of the output is a file";
  // Outputs that cannot be written fail before the load and the frames (a
  // missing input then goes unread), and a check that passes leaves no file.
  r = run("render " + f.dir + "/missing.ply --color " + f.cloud + "/x.png");
  EXPECT_EQ(r.code, 4) << r.out;
  EXPECT_NE(r.out.find(f.cloud + "/x.png"), std::string::npos) << r.out;
  r = run("render " + f.dir + "/missing.ply --size 8x8 --stats " + f.cloud + "/s.json --method depth --param 7");
  EXPECT_EQ(r.code, 4) << r.out;
  r = run("render " + f.dir + "/missing.ply --eye 0,0,1 --target 1,1,1 --save-camera " + f.cloud + "/c.json");
  EXPECT_EQ(r.code, 4) << r.out;
  r = run("convert " + f.dir + "/missing.ply " + f.cloud + "/x.ply");
  EXPECT_EQ(r.code, 4) << r.out;
  r = run("demo --points 1000 --out " + f.dir + "/demo_out --save-cloud " + f.cloud + "/room.ply");
  EXPECT_EQ(r.code, 4) << r.out;
  EXPECT_EQ(r.out.find("scanned"), std::string::npos) << "no scan before the error: " << r.out;
  r = run("bench --points 1000 --frames 1 --json " + f.cloud + "/b.json");
  EXPECT_EQ(r.code, 4) << r.out;
  EXPECT_EQ(r.out.find("frames per method"), std::string::npos) << "no frames before the error: " << r.out;
  const std::string fresh = f.dir + "/fresh/out.png";
  r = run("render " + f.dir + "/missing.ply --color " + fresh);
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_FALSE(std::filesystem::exists(fresh));
  write_file(f.dir + "/kept.json", "{\"earlier\": 1}\n");
  r = run("bench --points 1000 --frames 1 --methods bogus --json " + f.dir + "/kept.json");
  EXPECT_EQ(r.code, 2) << r.out;
  r = run("render " + f.dir + "/missing.ply --stats " + f.dir + "/kept.json");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_EQ(read_file(f.dir + "/kept.json"), "{\"earlier\": 1}\n") << "an existing file is left as it was";
  r = run("render --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("density"), std::string::npos);
  EXPECT_NE(r.out.find("{view}"), std::string::npos);
}

TEST(Cli, InfoAndConvert) {
  const Fixture& f = fx();
  write_file(f.dir + "/small.xyz", "589500.5 4200000.25 10 255 0 0\n589501.5 4200001.25 11 0 255 0\n");
  CliRun r = run("info " + f.dir + "/small.xyz");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("points:     2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("589500.500000"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rgb"), std::string::npos) << r.out;
  r = run("convert " + f.dir + "/small.xyz " + f.dir + "/small.ply");
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud c = read_cloud(f.dir + "/small.ply");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_NEAR(c.offset[1] + c.positions[1].y, 4200001.25, 1e-6);
  EXPECT_EQ(c.colors[1], pack_rgb(0, 255, 0));
  EXPECT_NE(r.out.find("wrote " + f.dir + "/small.ply: 2 points"), std::string::npos) << r.out;
  r = run("convert -q " + f.dir + "/small.xyz " + f.dir + "/quiet.ply");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(read_file(f.dir + "/quiet.ply"), read_file(f.dir + "/small.ply"));
  EXPECT_EQ(run("convert " + f.dir + "/small.xyz " + f.dir + "/small.las").code, 2);
}

TEST(Cli, EvalQuickWritesTheReport) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/eval";
  const CliRun r = run("eval --quick --points 100000 --size 96x96 --frames 1 --no-plots --out " + o);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("scene B4"), std::string::npos) << "progress names each scene";
  EXPECT_NE(read_file(o + "/REPORT.md").find("## Findings"), std::string::npos);
  EXPECT_EQ(run("eval --points 5 --out " + o).code, 2);
  // -q: the report's path alone.
  std::filesystem::remove(o + "/REPORT.md");
  const CliRun q = run("eval --quick --points 100000 --size 96x96 --frames 1 --no-plots -q --out " + o);
  ASSERT_EQ(q.code, 0) << q.out;
  EXPECT_EQ(q.out, o + "/REPORT.md\n");
  EXPECT_TRUE(std::filesystem::exists(o + "/REPORT.md"));
}

TEST(Cli, BenchRunsAndWritesJson) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/bench.json";
  CliRun r = run("bench --frames 2 --points 20000 --size 64x48 --methods none,density --json " + o);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(read_file(o));
  EXPECT_EQ(j["points"], 20000);
  EXPECT_EQ(j["frames"], 2);
  EXPECT_EQ(j["path"], "built-in room");
  ASSERT_EQ(j["methods"].size(), 2u);
  EXPECT_EQ(j["methods"][1]["method"], "density");
  EXPECT_GT(j["methods"][1]["ms"]["total"]["median"].get<double>(), 0.0);
  // Each frame's time, in the path's order; the median is one of them.
  const auto frame_ms = j["methods"][1]["frame_ms"].get<std::vector<double>>();
  ASSERT_EQ(frame_ms.size(), 2u);
  EXPECT_NE(std::find(frame_ms.begin(), frame_ms.end(), j["methods"][1]["ms"]["total"]["median"].get<double>()),
            frame_ms.end());
  EXPECT_GT(j["floors"]["stream_ms"].get<double>(), 0.0);
  // The floor reads what the projection reads: the positions and, the room
  // having colors, the colors its keys carry.
  EXPECT_EQ(j["floors"]["stream_bytes"].get<double>(), 20000.0 * 16);
  EXPECT_GT(j["memory_mib"]["frame_state"].get<double>(), 0.0);
  // The points asked into 2 MiB pages first (granted or not, said).
  ASSERT_TRUE(j.contains("huge_pages")) << j.dump();
  EXPECT_TRUE(j["huge_pages"]["points"].is_boolean());
  EXPECT_GE(j["huge_pages"]["seconds"].get<double>(), 0.0);
  EXPECT_NE(r.out.find("points: 2 MiB pages"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("x floor"), std::string::npos);
  EXPECT_NE(r.out.find("frame state <= 64 MiB"), std::string::npos) << r.out;
  // The room has colors (no eye-dome lighting): each row is shaded as it is
  // filled, one stage in the table and the JSON.
  EXPECT_TRUE(j["methods"][1]["shaded_in_fill"].get<bool>());
  EXPECT_EQ(j["methods"][1]["scattered_by_quarters"], 0);  // about 2 points a pixel in view
  EXPECT_EQ(j["methods"][1]["ms"]["shade"]["median"].get<double>(), 0.0);
  EXPECT_NE(r.out.find("density  fill+shade"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("density  shade"), std::string::npos) << r.out;
  EXPECT_TRUE(j["methods"][1]["filled_depth"].get<bool>());
  EXPECT_EQ(r.out.find("without the filled depth"), std::string::npos) << r.out;
  // Each thread's share of the stream, timed inside the stream's wall time.
  const auto& shares = j["floors"]["thread_stream_ms"];
  ASSERT_EQ(shares.size(), size_t(j["threads"].get<int>()));
  for (const auto& ms : shares) {
    EXPECT_GT(ms.get<double>(), 0.0);
    EXPECT_LE(ms.get<double>(), j["floors"]["stream_ms"].get<double>());
  }
  EXPECT_EQ(r.out.find("threads: each one's share") != std::string::npos, shares.size() > 1) << r.out;
  // The stream floor's best before and after the frames: the floor is the
  // lower, and a warning comes with a move of more than 10%.
  const double before = j["floors"]["stream_ms_before"].get<double>(), after = j["floors"]["stream_ms_after"].get<double>();
  EXPECT_GT(before, 0.0);
  EXPECT_GT(after, 0.0);
  EXPECT_EQ(j["floors"]["stream_ms"].get<double>(), std::min(before, after));
  EXPECT_NE(r.out.find("the stream's best before the frames"), std::string::npos) << r.out;
  const bool moved = std::max(before, after) > 1.10 * std::min(before, after);
  EXPECT_EQ(r.out.find("the stream floor moved") != std::string::npos, moved) << r.out;
  EXPECT_EQ(r.out.find("(floor unsteady: see above)") != std::string::npos, moved) << r.out;
  // --compare: each stage's median against that run's, read before the run.
  const std::string earlier = f.dir + "/bench_earlier.json";
  std::filesystem::copy_file(o, earlier, std::filesystem::copy_options::overwrite_existing);
  r = run("bench --frames 2 --points 20000 --size 64x48 --methods density,depth --compare " + earlier);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("compared with " + earlier + " (built-in room, 20000 points;"), std::string::npos) << r.out;
  char row[64];
  std::snprintf(row, sizeof row, "density  frame      %9.2f", j["methods"][1]["ms"]["total"]["median"].get<double>());
  EXPECT_NE(r.out.find(row), std::string::npos) << row << "\n" << r.out;
  std::snprintf(row, sizeof row, "density  x floor: projection %.2f -> ",
                j["methods"][1]["project_over_floor"].get<double>());
  EXPECT_NE(r.out.find(row), std::string::npos) << row << "\n" << r.out;
  EXPECT_NE(r.out.find("density  fill+shade"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("depth    (not in that run)"), std::string::npos) << r.out;
  write_file(f.dir + "/not_bench.json", "{\"earlier\": 1}\n");
  r = run("bench --frames 2 --points 20000 --size 64x48 --compare " + f.dir + "/not_bench.json");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_NE(r.out.find("not the JSON of `ssvis bench --json`"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("frames per method"), std::string::npos) << "refused before the scene: " << r.out;
  EXPECT_EQ(run("bench --frames 2 --compare " + f.dir + "/no_such.json").code, 3);
  r = run("bench --frames 2 --points 20000 --size 64x48 --methods none --threads 1 --no-huge-pages --no-depth --json " + o);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_FALSE(nlohmann::json::parse(read_file(o))["methods"][0]["filled_depth"].get<bool>());
  EXPECT_NE(r.out.find("frames: without the filled depth (--no-depth)"), std::string::npos) << r.out;
  EXPECT_EQ(nlohmann::json::parse(read_file(o))["floors"]["thread_stream_ms"].size(), 1u);
  EXPECT_FALSE(nlohmann::json::parse(read_file(o)).contains("huge_pages"));
  EXPECT_EQ(r.out.find("points: 2 MiB pages"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("threads: each one's share"), std::string::npos) << r.out;
  r = run("bench " + f.cloud + " --frames 2 --size 32x32 --methods depth");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(run("bench --frames 2 --methods magic").code, 2);
  // Progress while the frames run: a line after a view once --progress
  // seconds have passed (0: after every view); none with -q, which keeps
  // the results.
  r = run("bench --frames 3 --points 20000 --size 32x32 --methods none,depth --progress 0");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("ready in"), std::string::npos) << r.out;
  for (int v = 1; v <= 3; ++v)
    EXPECT_NE(r.out.find("] view " + std::to_string(v) + " of 3 drawn with every method"), std::string::npos) << r.out;
  r = run("bench --frames 3 --points 20000 --size 32x32 --methods none,depth --progress 0 -q");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.find(" of 3 drawn"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("ready in"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("depth    frame"), std::string::npos) << r.out;
  EXPECT_EQ(run("bench --frames 2 --progress -1").code, 2);
  // Along the views of a camera file, which gives the size.
  const std::string traj = f.dir + "/bench_path.json";
  write_cameras(traj, {demo_view('A', 40, 30), demo_view('B', 40, 30)});
  r = run("bench " + f.cloud + " --camera " + traj + " --frames 3 --methods density --json " + o);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("3 frames per method at 40x30; the 2 views of " + traj + " in turn"), std::string::npos) << r.out;
  const auto jc = nlohmann::json::parse(read_file(o));
  EXPECT_EQ(jc["width"], 40);
  EXPECT_EQ(jc["height"], 30);
  EXPECT_EQ(jc["frames"], 3);
  EXPECT_EQ(jc["path"], traj);
  r = run("bench " + f.cloud + " --camera " + traj + " --frames 1 --methods density");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("the first 1 of the 2 views of"), std::string::npos) << r.out;
  EXPECT_EQ(nlohmann::json::parse(read_file(o))["path"], traj) << "no --json: the file is left as it was";
  r = run("bench " + f.cloud + " --camera " + traj + " --size 40x30 --frames 1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--size does not apply to --camera"), std::string::npos) << r.out;
  write_cameras(traj, {demo_view('A', 40, 30), demo_view('B', 40, 32)});
  r = run("bench " + f.cloud + " --camera " + traj + " --frames 1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("camera 1 is 40x32, not the bench's 40x30"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("frames per method"), std::string::npos) << "refused before the load: " << r.out;
  write_file(traj, "{\"class_name\": \"PinholeCameraTrajectory\", \"parameters\": []}");
  r = run("bench " + f.cloud + " --camera " + traj + " --frames 1");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_EQ(run("bench --camera " + f.dir + "/no_such.json --frames 1").code, 3);
}

#ifdef SSVIS_HAVE_GL
// The floor targets are judged against the best stream floor the machine
// has read, kept between runs: a run in a slow minute cannot pass them on
// its own slow floor, and a better floor replaces the record's.
TEST(Cli, BenchJudgesAgainstTheBestFloorRecorded) {
  const Fixture& f = fx();
  const std::string rec = f.dir + "/floors/record.json", o = f.dir + "/bench_rec.json";
  const std::string args = "bench --frames 2 --points 20000 --size 64x48 --methods density --floor-record " + rec +
                           " --json " + o;
  std::filesystem::remove(rec);
  CliRun r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  auto j = nlohmann::json::parse(read_file(o));
  // A first run records its floor, and is judged against it.
  auto record = nlohmann::json::parse(read_file(rec));
  ASSERT_EQ(record["floors"].size(), 1u);
  const std::string key = record["floors"].begin().key();
  EXPECT_NE(key.find(j["device"].get<std::string>()), std::string::npos) << key;
  EXPECT_EQ(record["floors"][key]["stream_ms"].get<double>(), j["floors"]["stream_ms"].get<double>());
  EXPECT_EQ(j["floors"]["best_stream_ms"].get<double>(), j["floors"]["stream_ms"].get<double>());
  EXPECT_FALSE(j["floors"]["best_stream_recorded"].get<bool>());
  EXPECT_NE(r.out.find("this run's is the best this machine has read (kept in " + rec + ")"), std::string::npos)
      << r.out;
  // A better recorded floor is the targets' floor, and stays.
  record["floors"][key]["stream_ms"] = 1e-6;
  write_file(rec, record.dump());
  r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  j = nlohmann::json::parse(read_file(o));
  EXPECT_EQ(j["floors"]["best_stream_ms"].get<double>(), 1e-6);
  EXPECT_TRUE(j["floors"]["best_stream_recorded"].get<bool>());
  const auto& m = j["methods"][0];
  EXPECT_DOUBLE_EQ(m["project_over_best_floor"].get<double>(), m["ms"]["project"]["median"].get<double>() / 1e-6);
  EXPECT_NE(r.out.find("the floor targets are judged"), std::string::npos) << r.out;
  {
    const std::string label = "projection <= 1.5 x stream floor:";
    const size_t at = r.out.find(label);
    ASSERT_NE(at, std::string::npos) << r.out;
    const double printed = std::stod(r.out.substr(at + label.size()));
    EXPECT_NEAR(printed, m["project_over_best_floor"].get<double>(), 0.01 * printed) << r.out;
  }
  EXPECT_EQ(nlohmann::json::parse(read_file(rec))["floors"][key]["stream_ms"].get<double>(), 1e-6);
  // A worse one is replaced by this run's; other machines' entries are kept.
  record["floors"][key]["stream_ms"] = 1e6;
  record["floors"]["another machine"] = {{"stream_ms", 2.5}, {"date", "2026-01-01"}};
  write_file(rec, record.dump());
  r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  j = nlohmann::json::parse(read_file(o));
  record = nlohmann::json::parse(read_file(rec));
  EXPECT_EQ(record["floors"][key]["stream_ms"].get<double>(), j["floors"]["stream_ms"].get<double>());
  EXPECT_EQ(record["floors"]["another machine"]["stream_ms"].get<double>(), 2.5);
  // A file that is not a record is warned of and left as it is.
  write_file(rec, "not json");
  r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("is not a floor record"), std::string::npos) << r.out;
  EXPECT_EQ(read_file(rec), "not json");
  write_file(rec, "{\"floors\": [1, 2]}");
  r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("is not a floor record"), std::string::npos) << r.out;
  EXPECT_EQ(read_file(rec), "{\"floors\": [1, 2]}");
  // A record that cannot be written (its folder is a file) is warned of,
  // and not said to be kept.
  {
    const std::string blocker = f.dir + "/floors_blocker";
    write_file(blocker, "a file, not a folder");
    const CliRun w = run("bench --frames 2 --points 20000 --size 64x48 --methods density --floor-record " + blocker +
                         "/record.json");
    ASSERT_EQ(w.code, 0) << w.out;
    EXPECT_NE(w.out.find("cannot write the floor record"), std::string::npos) << w.out;
    EXPECT_NE(w.out.find("this run's is the best this machine has read"), std::string::npos) << w.out;
    EXPECT_EQ(w.out.find("kept in"), std::string::npos) << w.out;
    EXPECT_EQ(read_file(blocker), "a file, not a folder");
  }
  // Without a record: this run's floor alone, no file.
  std::filesystem::remove(rec);
  r = run(args + " --no-floor-record");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_FALSE(std::filesystem::exists(rec));
  EXPECT_EQ(r.out.find("this machine has read"), std::string::npos) << r.out;
}

TEST(Cli, GlBackendWritesTheSameFilesAsTheCpu) {
  const Fixture& f = fx();
  for (const char* b : {"cpu", "gl"}) {
    const std::string o = f.dir + "/backend_" + b;
    const CliRun r = run("render " + f.cloud + " --camera " + f.camera + " --backend " + b +
                         " --color " + o + "/c.png --depth " + o + "/d.pfm --point-depth " + o +
                         "/p.pfm --mask " + o + "/m.png --stats " + o + "/s.json");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const std::string c = f.dir + "/backend_cpu", g = f.dir + "/backend_gl";
  // No eye-dome lighting here (the room has colors): every byte is equal.
  for (const char* name : {"/c.png", "/m.png", "/d.pfm", "/p.pfm"})
    EXPECT_EQ(read_file(c + name), read_file(g + name)) << name;
  const auto sc = nlohmann::json::parse(read_file(c + "/s.json"));
  const auto sg = nlohmann::json::parse(read_file(g + "/s.json"));
  EXPECT_EQ(sc["points"], sg["points"]);
  EXPECT_EQ(sg["backend"], "gl");
  EXPECT_NE(sg["device"].get<std::string>().find("OpenGL"), std::string::npos);
  EXPECT_EQ(run("render " + f.cloud + " --backend vulkan").code, 2);
}

TEST(Cli, GlBackendWithoutAContextSaysWhatItTried) {
  const Fixture& f = fx();
  // libglvnd with no EGL vendor: no platform can make a context.
  const CliRun r = run("render " + f.cloud + " --backend gl --color " + f.dir +
                       "/noctx.png", "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json ");
  EXPECT_EQ(r.code, 5) << r.out;
  EXPECT_NE(r.out.find("device platform"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("surfaceless platform"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("loaded"), std::string::npos) << "checked before the load: " << r.out;
  EXPECT_FALSE(std::filesystem::exists(f.dir + "/noctx.png"));
}

TEST(Cli, GlBenchRunsAndWritesJson) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/bench_gl.json";
  const CliRun r = run("bench --backend gl --frames 2 --points 20000 --size 64x48 --methods depth,density --json " + o);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(read_file(o));
  EXPECT_EQ(j["backend"], "gl");
  ASSERT_EQ(j["methods"].size(), 2u);
  EXPECT_GT(j["methods"][1]["ms"]["total"]["median"].get<double>(), 0.0);
  EXPECT_GT(j["methods"][1]["ms"]["occlusion"]["median"].get<double>(), 0.0);
  EXPECT_GT(j["floors"]["stream_ms"].get<double>(), 0.0);
  EXPECT_TRUE(j["floors"]["thread_stream_ms"].empty());  // the GPU's floors: no CPU threads
  EXPECT_EQ(j["floors"]["stream_bytes"].get<double>(), 20000.0 * 16);  // positions and colors, as on the CPU
  EXPECT_NE(r.out.find("density / depth frame time"), std::string::npos);
}
#endif

TEST(Cli, DemoWritesItsImages) {
  const Fixture& f = fx();
  const std::string o = f.dir + "/demo";
  const CliRun r = run("demo --out " + o + " --points 60000 --size 96x96");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_png_rgb(o + "/side_by_side.png").width, 4 * 48);
  for (const char* v : {"A", "B"})
    for (const char* m : {"none", "fixed", "depth", "density"})
      EXPECT_TRUE(std::filesystem::exists(o + "/" + v + "_" + m + ".png")) << v << m;
  EXPECT_NE(r.out.find("see-through"), std::string::npos);
#ifdef SSVIS_HAVE_GL
  // On the GL backend: the same images and the same scores (the table's
  // last column, ms, aside).
  const std::string g = f.dir + "/demo_gl";
  const CliRun rg = run("demo --backend gl --out " + g + " --points 60000 --size 96x96");
  ASSERT_EQ(rg.code, 0) << rg.out;
  for (const char* v : {"A", "B"})
    for (const char* m : {"none", "fixed", "depth", "density"}) {
      const std::string name = std::string("/") + v + "_" + m;
      EXPECT_EQ(read_file(o + name + ".png"), read_file(g + name + ".png")) << name;
      EXPECT_EQ(read_file(o + name + "_mask.png"), read_file(g + name + "_mask.png")) << name;
    }
  auto scores = [](const std::string& out) {
    std::string rows;
    std::istringstream in(out);
    for (std::string line; std::getline(in, line);)
      if (line.size() > 2 && (line[0] == 'A' || line[0] == 'B') && line[1] == ' ')
      {
        std::string row = line.substr(0, line.find_last_of(' '));
        row.erase(row.find_last_not_of(' ') + 1);  // the ms column's padding
        rows += row + "\n";
      }
    return rows;
  };
  EXPECT_FALSE(scores(r.out).empty());
  EXPECT_EQ(scores(r.out), scores(rg.out));
#endif
}
