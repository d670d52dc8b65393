#include "ssvis/cloud.hpp"

#include <algorithm>

namespace ssvis {

Bounds PointCloud::bounds() const {
  Bounds b;
  if (positions.empty()) return b;
  float lo[3] = {positions[0].x, positions[0].y, positions[0].z};
  float hi[3] = {lo[0], lo[1], lo[2]};
  for (const Vec3f& p : positions) {
    lo[0] = std::min(lo[0], p.x), hi[0] = std::max(hi[0], p.x);
    lo[1] = std::min(lo[1], p.y), hi[1] = std::max(hi[1], p.y);
    lo[2] = std::min(lo[2], p.z), hi[2] = std::max(hi[2], p.z);
  }
  for (int i = 0; i < 3; ++i) {
    b.min[i] = offset[i] + lo[i];
    b.max[i] = offset[i] + hi[i];
  }
  return b;
}

}  // namespace ssvis
