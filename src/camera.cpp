// Pinhole cameras: construction, framing, and Open3D JSON.
#include "ssvis/camera.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "ssvis/error.hpp"

namespace ssvis {
namespace {

Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double norm(const Vec3d& a) { return std::sqrt(dot(a, a)); }

constexpr double kPi = 3.14159265358979323846;

}  // namespace

Vec3d Camera::eye() const {
  const Mat4d& m = world_to_camera;
  // eye = -R^T t
  Vec3d e{};
  for (int c = 0; c < 3; ++c)
    e[c] = -(m[0 * 4 + c] * m[3] + m[1 * 4 + c] * m[7] + m[2 * 4 + c] * m[11]);
  return e;
}

Camera look_at(const Vec3d& eye, const Vec3d& target, const Vec3d& up, double fov_y_deg,
               int width, int height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    fail_usage("image size " + std::to_string(width) + "x" + std::to_string(height) +
               " is outside 1x1 .. 16384x16384");
  if (!(fov_y_deg > 0 && fov_y_deg < 180))
    fail_usage("field of view " + std::to_string(fov_y_deg) + " deg is outside (0, 180)");
  Vec3d f = sub(target, eye);
  double fl = norm(f);
  if (!(fl > 0) || !std::isfinite(fl)) fail_usage("camera eye and target are the same point");
  f = {f[0] / fl, f[1] / fl, f[2] / fl};
  Vec3d r = cross(f, up);
  double rl = norm(r);
  if (!(rl > 1e-9 * std::max(1.0, norm(up))))
    fail_usage("camera up vector is parallel to the view direction (or zero)");
  r = {r[0] / rl, r[1] / rl, r[2] / rl};
  Vec3d d = cross(f, r);  // image down
  Camera cam;
  cam.width = width;
  cam.height = height;
  cam.fy = 0.5 * height / std::tan(0.5 * fov_y_deg * kPi / 180.0);
  cam.fx = cam.fy;
  cam.cx = 0.5 * width;
  cam.cy = 0.5 * height;
  const Vec3d* rows[3] = {&r, &d, &f};
  for (int i = 0; i < 3; ++i) {
    for (int c = 0; c < 3; ++c) cam.world_to_camera[i * 4 + c] = (*rows[i])[c];
    cam.world_to_camera[i * 4 + 3] = -dot(*rows[i], eye);
  }
  cam.world_to_camera[12] = cam.world_to_camera[13] = cam.world_to_camera[14] = 0;
  cam.world_to_camera[15] = 1;
  return cam;
}

Camera frame_cloud(const PointCloud& cloud, int width, int height, const Vec3d& up_in) {
  Bounds b = cloud.bounds();
  Vec3d c{(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, (b.min[2] + b.max[2]) / 2};
  double radius = 0.5 * norm(sub(b.max, b.min));
  if (!(radius > 0)) radius = 1;
  const double fov_y = 60;
  const double ty = std::tan(0.5 * fov_y * kPi / 180), tx = ty * width / double(height);
  // Look at the centre from the -y, +z side; then move back until all eight
  // corners of the bounds are inside the frustum (with a 5% margin).
  const double ul = norm(up_in);
  if (!(ul > 0) || !std::isfinite(ul)) fail_usage("the up vector is zero");
  const Vec3d up{up_in[0] / ul, up_in[1] / ul, up_in[2] / ul};
  // A horizontal direction: -y made perpendicular to up (or -z when up is
  // close to y).
  Vec3d ref{0, -1, 0};
  if (std::abs(dot(ref, up)) > 0.9) ref = {0, 0, -1};
  const double ru = dot(ref, up);
  Vec3d side{ref[0] - ru * up[0], ref[1] - ru * up[1], ref[2] - ru * up[2]};
  const double sl = norm(side);
  side = {side[0] / sl, side[1] / sl, side[2] / sl};
  const double el = 30 * kPi / 180;
  const Vec3d dir{std::cos(el) * side[0] + std::sin(el) * up[0], std::cos(el) * side[1] + std::sin(el) * up[1],
                  std::cos(el) * side[2] + std::sin(el) * up[2]};  // from the centre toward the eye
  Camera probe = look_at({c[0] + dir[0], c[1] + dir[1], c[2] + dir[2]}, c, up, fov_y, width, height);
  const Mat4d& m = probe.world_to_camera;
  double dist = 0;
  for (int k = 0; k < 8; ++k) {
    const Vec3d q{(k & 1 ? b.max : b.min)[0] - c[0], (k & 2 ? b.max : b.min)[1] - c[1],
                  (k & 4 ? b.max : b.min)[2] - c[2]};
    // Corner in camera axes relative to the centre; at eye distance d its
    // depth is d + qz.
    const double qx = m[0] * q[0] + m[1] * q[1] + m[2] * q[2];
    const double qy = m[4] * q[0] + m[5] * q[1] + m[6] * q[2];
    const double qz = m[8] * q[0] + m[9] * q[1] + m[10] * q[2];
    dist = std::max({dist, 1.05 * std::abs(qx) / tx - qz, 1.05 * std::abs(qy) / ty - qz});
  }
  dist = std::max(dist, 1e-3 * radius);
  const Vec3d eye{c[0] + dist * dir[0], c[1] + dist * dir[1], c[2] + dist * dir[2]};
  Camera cam = look_at(eye, c, up, fov_y, width, height);
  cam.near = std::max(1e-6, dist * 1e-4);
  return cam;
}

namespace {

double number(const nlohmann::json& j, const std::string& where) {
  if (!j.is_number()) throw std::runtime_error(where + " is not a number");
  double v = j.get<double>();
  if (!std::isfinite(v)) throw std::runtime_error(where + " is not finite");
  return v;
}

Camera camera_from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw std::runtime_error(where + " is not an object");
  if (!j.contains("intrinsic") || !j.contains("extrinsic"))
    throw std::runtime_error(where + " lacks \"intrinsic\" or \"extrinsic\"");
  const auto& in = j["intrinsic"];
  if (!in.is_object() || !in.contains("width") || !in.contains("height") ||
      !in.contains("intrinsic_matrix"))
    throw std::runtime_error(where + ".intrinsic lacks width, height or intrinsic_matrix");
  Camera cam;
  double w = number(in["width"], where + ".intrinsic.width");
  double h = number(in["height"], where + ".intrinsic.height");
  if (w < 1 || h < 1 || w > 16384 || h > 16384 || w != std::floor(w) || h != std::floor(h))
    throw std::runtime_error(where + ".intrinsic: size must be whole numbers in 1..16384");
  cam.width = int(w);
  cam.height = int(h);
  const auto& k = in["intrinsic_matrix"];
  if (!k.is_array() || k.size() != 9)
    throw std::runtime_error(where + ".intrinsic.intrinsic_matrix must hold 9 numbers");
  double km[9];
  for (int i = 0; i < 9; ++i) km[i] = number(k[i], where + ".intrinsic.intrinsic_matrix[" + std::to_string(i) + "]");
  // column-major: [fx 0 0, s fy 0, cx cy 1]
  if (km[3] != 0) throw std::runtime_error(where + ": skewed intrinsics are not supported");
  cam.fx = km[0];
  cam.fy = km[4];
  cam.cx = km[6] + 0.5;
  cam.cy = km[7] + 0.5;
  if (!(cam.fx > 0 && cam.fy > 0))
    throw std::runtime_error(where + ": focal lengths must be positive");
  // The renderer projects in floats: a larger value would make every point
  // land at infinity (an empty image, with no error).
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  if (!(cam.fx <= kFloatMax && cam.fy <= kFloatMax && std::abs(cam.cx) <= kFloatMax && std::abs(cam.cy) <= kFloatMax))
    throw std::runtime_error(where + ": focal lengths and principal point must be within a float's range (3.4e38)");
  const auto& e = j["extrinsic"];
  if (!e.is_array() || e.size() != 16)
    throw std::runtime_error(where + ".extrinsic must hold 16 numbers");
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      cam.world_to_camera[r * 4 + c] = number(e[c * 4 + r], where + ".extrinsic[" + std::to_string(c * 4 + r) + "]");
  const Mat4d& m = cam.world_to_camera;
  if (std::abs(m[12]) > 1e-9 || std::abs(m[13]) > 1e-9 || std::abs(m[14]) > 1e-9 ||
      std::abs(m[15] - 1) > 1e-9)
    throw std::runtime_error(where + ".extrinsic: last row must be 0 0 0 1");
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      double d = m[a * 4] * m[b * 4] + m[a * 4 + 1] * m[b * 4 + 1] + m[a * 4 + 2] * m[b * 4 + 2];
      if (std::abs(d - (a == b ? 1 : 0)) > 1e-4)
        throw std::runtime_error(where + ".extrinsic: rotation part is not orthonormal");
    }
  return cam;
}

nlohmann::json camera_to_json(const Camera& cam) {
  nlohmann::json j;
  j["class_name"] = "PinholeCameraParameters";
  std::vector<double> e(16);
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) e[c * 4 + r] = cam.world_to_camera[r * 4 + c];
  j["extrinsic"] = e;
  j["intrinsic"] = {{"width", cam.width},
                    {"height", cam.height},
                    {"intrinsic_matrix",
                     {cam.fx, 0.0, 0.0, 0.0, cam.fy, 0.0, cam.cx - 0.5, cam.cy - 0.5, 1.0}}};
  j["version_major"] = 1;
  j["version_minor"] = 0;
  return j;
}

}  // namespace

std::vector<Camera> read_cameras(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail_input(path + ": cannot open camera file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const nlohmann::json::parse_error& e) {
    fail_input(path + ": not valid JSON at byte " + std::to_string(e.byte) + ": " + e.what());
  }
  std::vector<Camera> cams;
  try {
    if (j.is_object() && j.contains("parameters")) {
      const auto& list = j["parameters"];
      if (!list.is_array()) throw std::runtime_error("\"parameters\" is not a list");
      for (size_t i = 0; i < list.size(); ++i)
        cams.push_back(camera_from_json(list[i], "parameters[" + std::to_string(i) + "]"));
      if (cams.empty()) throw std::runtime_error("the trajectory holds no camera");
    } else {
      cams.push_back(camera_from_json(j, "camera"));
    }
  } catch (const std::runtime_error& e) {
    fail_input(path + ": " + e.what());
  }
  return cams;
}

void write_cameras(const std::string& path, const std::vector<Camera>& cameras) {
  nlohmann::json j;
  if (cameras.size() == 1) {
    j = camera_to_json(cameras[0]);
  } else {
    j["class_name"] = "PinholeCameraTrajectory";
    j["parameters"] = nlohmann::json::array();
    for (const auto& c : cameras) j["parameters"].push_back(camera_to_json(c));
    j["version_major"] = 1;
    j["version_minor"] = 0;
  }
  std::ofstream f(path);
  if (!f) fail_output(path + ": cannot create camera file");
  f << j.dump(2) << "\n";
  if (!f) fail_output(path + ": write failed");
}

}  // namespace ssvis
