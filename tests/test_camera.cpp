// Cameras: look-at, framing, Open3D JSON.
#include <gtest/gtest.h>

#include <cmath>

#include "helpers.hpp"
#include "ssvis/bench.hpp"
#include "ssvis/error.hpp"
#include "ssvis/stages.hpp"

using namespace ssvis;
using ssvis::test::random_cube;
using ssvis::test::temp_dir;
using ssvis::test::write_file;

namespace {

// Projects a world point with `cam`; returns false when behind the camera.
bool to_pixel(const Camera& cam, const Vec3d& p, double& u, double& v, double& z) {
  const Mat4d& m = cam.world_to_camera;
  double q[3];
  for (int r = 0; r < 3; ++r) q[r] = m[r * 4] * p[0] + m[r * 4 + 1] * p[1] + m[r * 4 + 2] * p[2] + m[r * 4 + 3];
  z = q[2];
  if (z <= 0) return false;
  u = cam.fx * q[0] / z + cam.cx;
  v = cam.fy * q[1] / z + cam.cy;
  return true;
}

}  // namespace

TEST(Camera, LookAtPutsTheTargetInTheCentreAndUpUp) {
  const Camera c = look_at({1, 2, 3}, {4, 6, 3}, {0, 0, 1}, 90, 200, 100);
  double u, v, z;
  ASSERT_TRUE(to_pixel(c, {4, 6, 3}, u, v, z));
  EXPECT_NEAR(u, 100, 1e-9);
  EXPECT_NEAR(v, 50, 1e-9);
  EXPECT_NEAR(z, 5, 1e-9);
  ASSERT_TRUE(to_pixel(c, {4, 6, 4}, u, v, z));
  EXPECT_LT(v, 50) << "a point above the target is higher in the image (y down)";
  EXPECT_NEAR(c.fy, 50, 1e-9) << "90 degrees over 100 rows";
  const Vec3d e = c.eye();
  EXPECT_NEAR(e[0], 1, 1e-12);
  EXPECT_NEAR(e[1], 2, 1e-12);
  EXPECT_NEAR(e[2], 3, 1e-12);
  // A point to the right of the view direction (looking along (3,4,0) with
  // z up, right is (4,-3,0)) has u > centre.
  ASSERT_TRUE(to_pixel(c, {4 + 0.4, 6 - 0.3, 3}, u, v, z));
  EXPECT_GT(u, 100);
}

TEST(Camera, LookAtRejectsDegenerateSetups) {
  EXPECT_THROW(look_at({0, 0, 0}, {0, 0, 0}, {0, 0, 1}, 60, 10, 10), Error);
  EXPECT_THROW(look_at({0, 0, 0}, {0, 0, 5}, {0, 0, 1}, 60, 10, 10), Error);
  EXPECT_THROW(look_at({0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 180, 10, 10), Error);
  EXPECT_THROW(look_at({0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 60, 0, 10), Error);
}

TEST(Camera, FrameCloudSeesEveryPoint) {
  PointCloud c;
  c.offset = {589500, 4200000, 50};
  for (int i = 0; i < 8; ++i) c.positions.push_back({float(i & 1 ? 10 : -3), float(i & 2 ? 4 : -1), float(i & 4 ? 2 : 0)});
  for (auto [w, h] : {std::pair{640, 480}, {300, 900}}) {
    const Camera cam = frame_cloud(c, w, h);
    PointImage img;
    ProjectStats st;
    project(c, cam, img, &st);
    EXPECT_EQ(st.culled, 0u) << w << "x" << h;
  }
}

TEST(Camera, FrameCloudFollowsUp) {
  // A cloud that is tall along y: with up = +y the point at the top of the
  // cloud is above the centre in the image, and every point is in view.
  PointCloud c;
  for (int i = 0; i <= 10; ++i) c.positions.push_back({0.1f * float(i % 2), float(i), 0.2f * float(i % 3)});
  const Camera cam = frame_cloud(c, 200, 300, {0, 1, 0});
  double u, v, z, ut, vt, zt;
  ASSERT_TRUE(to_pixel(cam, {0.05, 5, 0.2}, u, v, z));
  ASSERT_TRUE(to_pixel(cam, {0.05, 10, 0.2}, ut, vt, zt));
  EXPECT_LT(vt, v) << "y is up in the image";
  PointImage img;
  ProjectStats st;
  project(c, cam, img, &st);
  EXPECT_EQ(st.culled, 0u);
  EXPECT_THROW(frame_cloud(c, 10, 10, {0, 0, 0}), Error);
}

TEST(Camera, Open3DJsonRoundTripAndConventions) {
  const std::string d = temp_dir("camera");
  // Open3D's own example: a 640x480 camera with cx = 319.5 (pixel centres at
  // whole numbers); ssvis puts centres at +0.5, so cx becomes 320.
  write_file(d + "/o3d.json", R"({
    "class_name" : "PinholeCameraParameters",
    "extrinsic" : [1,0,0,0, 0,-1,0,0, 0,0,-1,0, 0.5,1.5,2.5,1],
    "intrinsic" : { "height" : 480, "intrinsic_matrix" : [525,0,0, 0,526,0, 319.5,239.5,1], "width" : 640 },
    "version_major" : 1, "version_minor" : 0 })");
  const auto cams = read_cameras(d + "/o3d.json");
  ASSERT_EQ(cams.size(), 1u);
  const Camera& c = cams[0];
  EXPECT_EQ(c.width, 640);
  EXPECT_EQ(c.height, 480);
  EXPECT_EQ(c.fx, 525);
  EXPECT_EQ(c.fy, 526);
  EXPECT_EQ(c.cx, 320);
  EXPECT_EQ(c.cy, 240);
  // Column-major: the translation is the 4th column, m[r][3].
  EXPECT_EQ(c.world_to_camera[3], 0.5);
  EXPECT_EQ(c.world_to_camera[7], 1.5);
  EXPECT_EQ(c.world_to_camera[11], 2.5);
  EXPECT_EQ(c.world_to_camera[5], -1);
  write_cameras(d + "/back.json", {c, look_at({0, 0, 0}, {1, 1, 1}, {0, 0, 1}, 50, 64, 32)});
  const auto back = read_cameras(d + "/back.json");
  ASSERT_EQ(back.size(), 2u) << "two cameras make a PinholeCameraTrajectory";
  EXPECT_EQ(back[0].world_to_camera, c.world_to_camera);
  EXPECT_EQ(back[0].cx, c.cx);
  EXPECT_EQ(back[1].width, 64);
}

TEST(Camera, BadJson) {
  const std::string d = temp_dir("camera_bad");
  auto expect_bad = [&](const std::string& name, const std::string& text, const std::string& where) {
    write_file(d + "/" + name, text);
    try {
      read_cameras(d + "/" + name);
      ADD_FAILURE() << name;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Input);
      EXPECT_NE(std::string(e.what()).find(where), std::string::npos) << e.what();
    }
  };
  expect_bad("syntax.json", "{ \"intrinsic\": ", "not valid JSON");
  expect_bad("empty.json", "{}", "lacks");
  expect_bad("k.json", R"({"extrinsic":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":4,"height":4,"intrinsic_matrix":[1,2]}})", "9 numbers");
  expect_bad("rot.json", R"({"extrinsic":[2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":4,"height":4,"intrinsic_matrix":[1,0,0,0,1,0,2,2,1]}})", "orthonormal");
  expect_bad("size.json", R"({"extrinsic":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":-4,"height":4,"intrinsic_matrix":[1,0,0,0,1,0,2,2,1]}})", "size");
  expect_bad("traj.json", R"({"class_name":"PinholeCameraTrajectory","parameters":[]})", "no camera");
  expect_bad("fx.json", R"({"extrinsic":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":4,"height":4,"intrinsic_matrix":[1e39,0,0,0,1,0,2,2,1]}})", "float's range");
  expect_bad("cy.json", R"({"extrinsic":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":4,"height":4,"intrinsic_matrix":[1,0,0,0,1,0,2,-1e39,1]}})", "float's range");
  expect_bad("traj2.json", R"({"parameters":[{"extrinsic":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"intrinsic":{"width":4,"height":4,"intrinsic_matrix":[1,0,0,0,1,0,2,2,1]}}, 5]})", "parameters[1]");
  try {
    read_cameras(d + "/missing.json");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
  }
}

// The bench's orbit: n cameras at the default framing's distance and height
// from the bounds' centre, swinging +-30 degrees around it; the first is the
// default framing itself. The room path stays inside the room at eye height.
TEST(BenchPath, OrbitSwingsAroundTheDefaultFraming) {
  const PointCloud c = random_cube(2000, -1, 3, 2, false);
  const int n = 12;
  const std::vector<Camera> path = bench_path(c, false, n, 64, 48);
  ASSERT_EQ(path.size(), size_t(n));
  const Camera base = frame_cloud(c, 64, 48);
  const Vec3d e0 = base.eye(), centre{1, 1, 1};
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(path[0].eye()[k], e0[k], 1e-9);
  const double r0 = std::hypot(e0[0] - centre[0], e0[1] - centre[1]);
  double widest = 0;
  for (const Camera& cam : path) {
    const Vec3d e = cam.eye();
    EXPECT_NEAR(std::hypot(e[0] - centre[0], e[1] - centre[1]), r0, 0.02 * r0);
    EXPECT_NEAR(e[2], e0[2], 1e-9);
    EXPECT_EQ(cam.near, base.near);
    const double a = std::atan2(e[1] - centre[1], e[0] - centre[0]) - std::atan2(e0[1] - centre[1], e0[0] - centre[0]);
    widest = std::max(widest, std::abs(std::remainder(a, 2 * 3.14159265358979)));
  }
  EXPECT_NEAR(widest, 3.14159265358979 / 6, 0.05);
  for (const Camera& cam : bench_path(c, true, n, 64, 48)) {
    const Vec3d e = cam.eye();
    EXPECT_GT(e[0], 0.5);
    EXPECT_LT(e[0], 7.5);
    EXPECT_GT(e[1], 0.5);
    EXPECT_LT(e[1], 5.5);
    EXPECT_DOUBLE_EQ(e[2], 1.6);
  }
}

// The bench's methods take turns view by view (so that the machine's drift
// falls on all of them alike), and each method's statistics are its own.
TEST(Bench, MethodsTakeTurnsViewByView) {
  const PointCloud c = random_cube(3000, -1, 1, 4, true);
  BenchOptions o;
  o.width = 48, o.height = 32, o.frames = 3;
  o.room_path = false;
  o.methods = {Method::None, Method::Density};
  std::vector<std::pair<int, Method>> order;
  o.on_frame = [&](int view, Method m, const RenderStats&) { order.emplace_back(view, m); };
  const BenchResult r = run_bench(c, o);
  const std::vector<std::pair<int, Method>> want{{0, Method::None}, {0, Method::Density}, {1, Method::None},
                                                 {1, Method::Density}, {2, Method::None}, {2, Method::Density}};
  EXPECT_EQ(order, want);
  ASSERT_EQ(r.methods.size(), 2u);
  EXPECT_EQ(r.methods[0].method, Method::None);
  EXPECT_EQ(r.methods[0].pyramid.median, 0.0);  // none builds no pyramid
  EXPECT_GT(r.methods[1].pyramid.median, 0.0);
}

// Cameras given (ssvis bench --camera): the path is theirs, in turn,
// repeated to the frames asked; each must be the bench's size.
TEST(Bench, FollowsTheCamerasGivenInTurn) {
  const PointCloud c = random_cube(3000, -1, 1, 4, true);
  BenchOptions o;
  o.width = 48, o.height = 32, o.frames = 5;
  o.methods = {Method::Density};
  const Camera toward = look_at({0, 0, 6}, {0, 0, 0}, {0, 1, 0}, 60, 48, 32);
  const Camera away = look_at({0, 0, 6}, {0, 0, 12}, {0, 1, 0}, 60, 48, 32);
  o.cameras = {toward, away};
  std::vector<size_t> pixels;
  o.on_frame = [&](int, Method, const RenderStats& s) { pixels.push_back(s.project.pixels); };
  const BenchResult r = run_bench(c, o);
  ASSERT_EQ(r.methods.size(), 1u);
  EXPECT_EQ(r.methods[0].frame_ms.size(), 5u);
  ASSERT_EQ(pixels.size(), 5u);
  for (size_t i = 0; i < 5; ++i) {
    if (i % 2 == 0)
      EXPECT_GT(pixels[i], 100u) << "view " << i << " looks at the cube";
    else
      EXPECT_EQ(pixels[i], 0u) << "view " << i << " looks away";
  }
  o.cameras = {toward, look_at({0, 0, 6}, {0, 0, 0}, {0, 1, 0}, 60, 48, 30)};
  try {
    run_bench(c, o);
    ADD_FAILURE() << "a camera of another size";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("camera 1 is 48x30"), std::string::npos) << e.what();
  }
}
