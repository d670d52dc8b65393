// Pinhole cameras, Open3D's conventions.
//
// Camera axes: x right, y down, z forward (the camera looks along +z).
// View-space depth is the camera z of a point, in scene units.
// Image coordinates: u = fx * x / z + cx, v = fy * y / z + cy; the pixel
// (i, j) covers [i, i+1) x [j, j+1), so its centre is (i + 0.5, j + 0.5).
// Open3D puts pixel centres at whole numbers (cx = width/2 - 0.5 for a
// centred principal point); the JSON reader adds 0.5 to cx, cy and the
// writer subtracts it, so files round-trip exactly.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "ssvis/cloud.hpp"

namespace ssvis {

using Vec3d = std::array<double, 3>;
// 4x4 matrix, row-major in memory: m[r * 4 + c].
using Mat4d = std::array<double, 16>;

struct Camera {
  int width = 1024;   // pixels
  int height = 1024;  // pixels
  double fx = 886.8, fy = 886.8;  // focal lengths, pixels
  double cx = 512, cy = 512;      // principal point, pixels (ssvis convention)
  // World to camera (the extrinsic): p_cam = R p_world + t.
  Mat4d world_to_camera{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  // Points with view-space depth at or below `near` (scene units, 0 or
  // more: the renderers refuse a camera with a negative one) are culled.
  double near = 1e-3;

  Vec3d eye() const;  // camera centre in world coordinates
};

// A camera at `eye` looking at `target`, `up` pointing up in the image,
// vertical field of view `fov_y_deg` degrees, centred principal point.
// Throws Error(Usage) for a degenerate setup (eye == target, up parallel to
// the view direction, fov outside (0, 180), size < 1).
Camera look_at(const Vec3d& eye, const Vec3d& target, const Vec3d& up, double fov_y_deg,
               int width, int height);

// A camera that frames the whole cloud: looking at the centre of its bounds
// from 30 degrees above the horizon (for `up` = +z: from the -y side), 60
// degree vertical fov, just far enough that every corner of the bounds is
// in view with a 5% margin. Throws Error(Usage) for a zero `up`.
Camera frame_cloud(const PointCloud& cloud, int width, int height, const Vec3d& up = {0, 0, 1});

// Reads Open3D JSON: a PinholeCameraParameters object (one camera) or a
// PinholeCameraTrajectory (its "parameters" list). Throws Error(Input).
std::vector<Camera> read_cameras(const std::string& path);
// Writes one camera as PinholeCameraParameters, or several as a
// PinholeCameraTrajectory. Throws Error(Output).
void write_cameras(const std::string& path, const std::vector<Camera>& cameras);

}  // namespace ssvis
