// Ground truth and scores of the evaluation (see eval.hpp).
#include <cmath>
#include <limits>

#include "ssvis/eval.hpp"

namespace ssvis {

Image<float> mesh_depth(const Scene& scene, const Camera& cam) {
  Image<float> out(cam.width, cam.height, 0.0f);
  const Vec3d eye = cam.eye();
  const Mat4d& m = cam.world_to_camera;
  const SceneIndex index(scene);
#pragma omp parallel for schedule(dynamic, 4)
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const double dc[3] = {(x + 0.5 - cam.cx) / cam.fx, (y + 0.5 - cam.cy) / cam.fy, 1.0};
      const double len = std::sqrt(dc[0] * dc[0] + dc[1] * dc[1] + 1.0);
      Vec3d d;  // R^T dc / |dc|
      for (int k = 0; k < 3; ++k) d[size_t(k)] = (m[k] * dc[0] + m[4 + k] * dc[1] + m[8 + k] * dc[2]) / len;
      const double t = index.raycast(eye, d);
      if (std::isfinite(t)) out.at(x, y) = float(t / len);
    }
  return out;
}

std::vector<float> mesh_depth_at_points(const Scene& scene, const PointCloud& cloud,
                                        const Camera& cam) {
  std::vector<float> out(cloud.size(), std::numeric_limits<float>::infinity());
  const Vec3d eye = cam.eye();
  const Mat4d& m = cam.world_to_camera;
  const SceneIndex index(scene);
#pragma omp parallel for schedule(dynamic, 4096)
  for (int64_t i = 0; i < int64_t(cloud.size()); ++i) {
    const Vec3f p = cloud.positions[size_t(i)];
    const Vec3d w{cloud.offset[0] + p.x, cloud.offset[1] + p.y, cloud.offset[2] + p.z};
    const double z = m[8] * w[0] + m[9] * w[1] + m[10] * w[2] + m[11];
    const Vec3d d{w[0] - eye[0], w[1] - eye[1], w[2] - eye[2]};
    const double dist = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(dist > 0) || !(z > 0)) continue;
    const double t = index.raycast(eye, {d[0] / dist, d[1] / dist, d[2] / dist});
    if (std::isfinite(t)) out[size_t(i)] = float(z * t / dist);
  }
  return out;
}

double depth_psnr(const Image<float>& a, const Image<float>& b, double far) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = (double(a.data[i]) - double(b.data[i])) / far;
    sum += d * d;
  }
  if (sum == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(double(a.size()) / sum);
}

double Classification::precision() const { return tp + fp ? double(tp) / double(tp + fp) : 1.0; }
double Classification::recall() const { return tp + fn ? double(tp) / double(tp + fn) : 1.0; }
double Classification::f1() const {
  return 2 * tp + fp + fn ? 2.0 * double(tp) / double(2 * tp + fp + fn) : 1.0;
}
double Classification::see_through() const { return occluded ? double(fn) / double(occluded) : 0.0; }

Classification classify(const Image<uint8_t>& mask, const std::vector<uint8_t>& occ) {
  Classification c;
  for (size_t i = 0; i < mask.size(); ++i) {
    const uint8_t m = mask.data[i];
    if (m == kMaskEmpty) continue;
    ++c.pixels;
    const bool o = occ[i] != 0, removed = m == kMaskRemoved;
    c.occluded += o;
    c.tp += o && removed;
    c.fp += !o && removed;
    c.fn += o && !removed;
  }
  return c;
}

}  // namespace ssvis
