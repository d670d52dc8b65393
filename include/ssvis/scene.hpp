// The built-in indoor scene: a room of boxes with known surfaces, scanned like
// a LiDAR. It serves the demo, the tests and the evaluation, which need
// ground truth: every surface is an axis-aligned box, so visibility is exact.
// Scene units are metres; z is up; the room spans [0, 8] x [0, 6] x [0, 3].
#pragma once
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "ssvis/camera.hpp"
#include "ssvis/cloud.hpp"

namespace ssvis {

struct SceneBox {
  Vec3d min, max;
  uint32_t color;      // pack_rgb
  std::string label;   // "wall", "floor", "table", "desk", "display", "chair" ...
};

struct Scene {
  std::vector<SceneBox> boxes;

  // Distance along the unit direction `dir` from `origin` to the first box
  // surface, +infinity when none; `hit` receives the box index (or -1).
  double raycast(const Vec3d& origin, const Vec3d& dir, int* hit = nullptr) const;
  // Index of the first box whose label is `label`, or -1.
  int find(const std::string& label) const;
};

// A bounding-volume hierarchy over a scene's boxes, for casting many rays:
// the same distance and box as Scene::raycast, to the bit (of boxes hit at
// the same distance, the lowest index), in a fraction of its box tests (the
// room: about 16 tests of a node or a box a ray, against 170 boxes). It
// copies the boxes' bounds: build it after the scene's last change. Safe to
// cast from on many threads; no allocation per ray.
class SceneIndex {
 public:
  explicit SceneIndex(const Scene& scene);
  double raycast(const Vec3d& origin, const Vec3d& dir, int* hit = nullptr) const;
  size_t nodes() const { return nodes_.size(); }
  int depth() const { return depth_; }  // the most nodes on a path from the root

 private:
  struct Node {
    Vec3d min, max;
    uint32_t first;  // a leaf's first entry in boxes_; an inner node's second child (its first is the next node)
    uint32_t count;  // a leaf's boxes; 0 for an inner node
  };
  struct Box {
    Vec3d min, max;
    int index;  // in Scene::boxes
  };
  std::vector<Node> nodes_;
  std::vector<Box> boxes_;     // in the leaves' order
  std::vector<Box> by_index_;  // in the scene's order, for rays the hierarchy does not take (see raycast)
  bool linear_ = false;        // a bound is NaN: every ray takes the boxes in order
  int depth_ = 0;
};

// The room: floor, ceiling, four walls, a table, a desk with a display, four
// chairs, a shelf with books, a cabinet.
Scene make_indoor_scene();

struct ScanOptions {
  size_t points = 1'000'000;  // exact number of points produced
  uint64_t seed = 1;
  double range_noise = 0.001;  // standard deviation along the ray, metres
  // Mixed pixels, as real scanners make at edges: this share of the rays
  // also probe a ray 0.3 degrees beside them, and where the two ranges
  // differ by more than 5 cm (an edge) the point lands at a random range
  // between them: a stray point in the air near the edge. 0 turns it off.
  double stray_probe = 0.05;
  // Scanner stations (metres, inside the room); empty: the default three.
  std::vector<Vec3d> stations;
};

// Scans the scene from each station with an equal-angle grid of rays (a
// little jitter, so density falls with distance and incidence), splitting the
// points evenly between stations. Colors are the box colors with a pattern;
// stray points (see ScanOptions::stray_probe) take the near box's color.
// `labels`, when given, receives the box index of each point.
// Deterministic for a given seed, whatever the thread count.
PointCloud scan_scene(const Scene& scene, const ScanOptions& options,
                      std::vector<uint16_t>* labels = nullptr);

// The demo's two viewpoints: A looks across the table toward the desk, B
// looks at the desk and display from the side.
Camera demo_view(char which, int width, int height);

// Ground truth: 1 for each point of `cloud` hidden from the camera centre by
// a scene surface nearer than its distance minus `eps` (metres), else 0.
std::vector<uint8_t> true_occluded(const Scene& scene, const PointCloud& cloud,
                                   const Camera& camera, double eps = 0.005);

}  // namespace ssvis
