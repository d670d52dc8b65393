// The built-in indoor scene and its LiDAR-like scanner (see scene.hpp).
#include "ssvis/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ssvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

uint64_t mix(uint64_t x) {  // splitmix64 finaliser
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
double unit(uint64_t h) { return double(h >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)

void add(Scene& s, Vec3d lo, Vec3d hi, uint32_t color, const std::string& label) {
  s.boxes.push_back(SceneBox{lo, hi, color, label});
}

void add_chair(Scene& s, double x, double y, int back_side /*0 -y,1 +y,2 -x,3 +x*/) {
  const uint32_t c = pack_rgb(40, 90, 160), legs = pack_rgb(60, 60, 60);
  const double h = 0.22;
  add(s, {x - h, y - h, 0.44}, {x + h, y + h, 0.48}, c, "chair");
  for (int i = 0; i < 4; ++i) {
    const double lx = x + ((i & 1) ? h - 0.04 : -h), ly = y + ((i & 2) ? h - 0.04 : -h);
    add(s, {lx, ly, 0}, {lx + 0.04, ly + 0.04, 0.44}, legs, "chair");
  }
  Vec3d lo{x - h, y - h, 0.48}, hi{x + h, y + h, 0.95};
  if (back_side == 0) hi[1] = lo[1] + 0.04;
  if (back_side == 1) lo[1] = hi[1] - 0.04;
  if (back_side == 2) hi[0] = lo[0] + 0.04;
  if (back_side == 3) lo[0] = hi[0] - 0.04;
  add(s, lo, hi, c, "chair");
}

}  // namespace

namespace {

// Scene::raycast's test of each box in turn (B: SceneBox or SceneIndex's
// copy of the bounds, in the scene's order); bi receives the box's index.
template <class B>
double first_hit_in_order(const std::vector<B>& boxes, const Vec3d& o, const Vec3d& d, int& bi) {
  double best = std::numeric_limits<double>::infinity();
  bi = -1;
  for (size_t b = 0; b < boxes.size(); ++b) {
    const B& bx = boxes[b];
    double t0 = -std::numeric_limits<double>::infinity(), t1 = best;
    bool miss = false;
    for (int a = 0; a < 3 && !miss; ++a) {
      if (d[a] == 0) {
        if (o[a] < bx.min[a] || o[a] > bx.max[a]) miss = true;
        continue;
      }
      const double inv = 1.0 / d[a];
      double ta = (bx.min[a] - o[a]) * inv, tb = (bx.max[a] - o[a]) * inv;
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) miss = true;
    }
    if (miss) continue;
    const double t = t0 > 0 ? t0 : t1;  // from inside a box: its far side
    if (t > 0 && t < best) best = t, bi = int(b);
  }
  return best;
}

// The distances t0 (entry) and t1 (exit) of the ray o + t d through the box
// [lo, hi], unclipped; false where it misses. The same quotients and
// comparisons as first_hit_in_order, with inv[a] = 1 / d[a] taken once.
[[gnu::always_inline]] inline bool slabs(const Vec3d& lo, const Vec3d& hi, const Vec3d& o, const Vec3d& d,
                                         const Vec3d& inv, double& t0, double& t1) {
  t0 = -std::numeric_limits<double>::infinity();
  t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    double ta = (lo[a] - o[a]) * inv[a], tb = (hi[a] - o[a]) * inv[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return !(t0 > t1);
}

double area(const Vec3d& lo, const Vec3d& hi) {
  const double x = hi[0] - lo[0], y = hi[1] - lo[1], z = hi[2] - lo[2];
  return x * y + y * z + z * x;
}

// A path from the root holds at most this many nodes (deeper, a node is a
// leaf of all its boxes): the traversal's stack is this long.
constexpr int kMostDepth = 48;

}  // namespace

double Scene::raycast(const Vec3d& o, const Vec3d& d, int* hit) const {
  int bi = -1;
  const double best = first_hit_in_order(boxes, o, d, bi);
  if (hit) *hit = bi;
  return best;
}

// Built top down by the surface area heuristic (each split the one of least
// area x boxes on both sides, over the boxes sorted by their centres on each
// axis), leaves of 1 to 4 boxes.
SceneIndex::SceneIndex(const Scene& scene) {
  by_index_.reserve(scene.boxes.size());
  for (size_t i = 0; i < scene.boxes.size(); ++i)
    by_index_.push_back(Box{scene.boxes[i].min, scene.boxes[i].max, int(i)});
  boxes_ = by_index_;
  // The slab test takes a box with min > max on an axis as the box between
  // them (unless the ray is parallel to that axis: then it misses), so the
  // nodes bound each box's lesser and greater bound. A NaN bound makes the
  // test ignore the axis, which no node can bound: such a scene takes the
  // boxes in order.
  for (const Box& b : boxes_)
    for (size_t a = 0; a < 3; ++a) linear_ = linear_ || std::isnan(b.min[a]) || std::isnan(b.max[a]);
  if (boxes_.empty() || linear_) return;
  nodes_.reserve(2 * boxes_.size());
  std::vector<double> right_area(boxes_.size() + 1);
  // Box i's extent: on each axis from its lesser bound to its greater.
  auto extent = [&](size_t i, Vec3d& lo, Vec3d& hi) {
    for (size_t a = 0; a < 3; ++a)
      lo[a] = std::min(boxes_[i].min[a], boxes_[i].max[a]), hi[a] = std::max(boxes_[i].min[a], boxes_[i].max[a]);
  };
  // The extents of boxes [first, first + count) into [lo, hi].
  auto grow = [&](size_t first, size_t count, Vec3d& lo, Vec3d& hi) {
    for (size_t i = first; i < first + count; ++i) {
      Vec3d blo, bhi;
      extent(i, blo, bhi);
      for (size_t a = 0; a < 3; ++a) lo[a] = std::min(lo[a], blo[a]), hi[a] = std::max(hi[a], bhi[a]);
    }
  };
  auto bounds = [&](size_t first, size_t count, Vec3d& lo, Vec3d& hi) {
    extent(first, lo, hi);
    grow(first + 1, count - 1, lo, hi);
  };
  auto sort_on = [&](size_t first, size_t count, size_t a) {
    std::sort(boxes_.begin() + std::ptrdiff_t(first), boxes_.begin() + std::ptrdiff_t(first + count),
              [a](const Box& p, const Box& q) {
                const double cp = p.min[a] + p.max[a], cq = q.min[a] + q.max[a];
                return cp < cq || (cp == cq && p.index < q.index);
              });
  };
  auto build = [&](auto& self, size_t first, size_t count, int depth) -> void {
    const size_t at = nodes_.size();
    depth_ = std::max(depth_, depth);
    nodes_.push_back(Node{});
    bounds(first, count, nodes_[at].min, nodes_[at].max);
    const double parent = area(nodes_[at].min, nodes_[at].max);
    // The best split: boxes [first, first + left) and the rest, on axis best_axis.
    double best_cost = std::numeric_limits<double>::infinity();
    size_t best_axis = 0, left = 0;
    if (count > 1 && depth < kMostDepth) {
      for (size_t a = 0; a < 3; ++a) {
        sort_on(first, count, a);
        Vec3d lo, hi;
        extent(first + count - 1, lo, hi);
        for (size_t k = count - 1; k >= 1; --k) {  // right_area[k]: boxes k .. count - 1
          grow(first + k, 1, lo, hi);
          right_area[k] = area(lo, hi);
        }
        extent(first, lo, hi);
        for (size_t k = 1; k < count; ++k) {  // boxes 0 .. k - 1 left
          grow(first + k - 1, 1, lo, hi);
          const double cost = area(lo, hi) * double(k) + right_area[k] * double(count - k);
          if (cost < best_cost) best_cost = cost, best_axis = a, left = k;
        }
      }
    }
    // A leaf where a split costs more than testing every box (a node's test
    // counted as one box's), unless it holds more than 4.
    const bool leaf = left == 0 || (count <= 4 && parent + best_cost >= parent * double(count));
    if (leaf) {
      nodes_[at].first = uint32_t(first);
      nodes_[at].count = uint32_t(count);
      return;
    }
    sort_on(first, count, best_axis);
    self(self, first, left, depth + 1);
    nodes_[at].first = uint32_t(nodes_.size());
    nodes_[at].count = 0;
    self(self, first + left, count - left, depth + 1);
  };
  build(build, 0, boxes_.size(), 1);
}

// Scene::raycast's result is the least of the boxes' distances t (entry, or
// exit from inside) that are > 0, and of equal ones the lowest index: its
// clip of each box to the best distance so far only drops boxes that could
// not beat it. A node's slab distances bound those of the boxes below it
// (its bounds contain theirs, and rounding keeps order), so a node entered
// beyond the best distance, or left before 0, is skipped. Origins or
// directions that are not finite, or a direction whose 1 / d overflows (a
// component below 2^-1024), take the boxes in the scene's order instead:
// there a NaN could make the result depend on the order.
double SceneIndex::raycast(const Vec3d& o, const Vec3d& d, int* hit) const {
  Vec3d inv{};
  bool plain = true;
  for (int a = 0; a < 3; ++a) {
    plain = plain && std::isfinite(o[a]) && std::isfinite(d[a]);
    if (d[a] != 0) inv[a] = 1.0 / d[a], plain = plain && std::isfinite(inv[a]);
  }
  int bi = -1;
  double best = std::numeric_limits<double>::infinity();
  if (!plain || linear_) {
    best = first_hit_in_order(by_index_, o, d, bi);
  } else if (!nodes_.empty()) {
    struct Entry {
      uint32_t node;
      double t0;
    };
    Entry stack[kMostDepth];
    int sp = 0;
    double t0, t1;
    uint32_t n = 0;
    bool go = slabs(nodes_[0].min, nodes_[0].max, o, d, inv, t0, t1) && t1 > 0;
    while (go) {
      const Node& node = nodes_[n];
      if (node.count) {
        for (uint32_t i = node.first; i < node.first + node.count; ++i) {
          const Box& b = boxes_[i];
          if (!slabs(b.min, b.max, o, d, inv, t0, t1)) continue;
          const double t = t0 > 0 ? t0 : t1;
          if (t > 0 && (t < best || (t == best && b.index < bi))) best = t, bi = b.index;
        }
      } else {
        uint32_t a = n + 1, b = node.first;
        double a0, a1, b0, b1;
        const bool ha = slabs(nodes_[a].min, nodes_[a].max, o, d, inv, a0, a1) && a1 > 0 && !(a0 > best);
        const bool hb = slabs(nodes_[b].min, nodes_[b].max, o, d, inv, b0, b1) && b1 > 0 && !(b0 > best);
        if (ha && hb) {  // the nearer first, the other on the stack
          if (b0 < a0) std::swap(a, b), std::swap(a0, b0);
          stack[sp++] = Entry{b, b0};
          n = a;
          continue;
        }
        if (ha || hb) {
          n = ha ? a : b;
          continue;
        }
      }
      go = false;
      while (sp > 0) {
        const Entry e = stack[--sp];
        if (!(e.t0 > best)) {
          n = e.node, go = true;
          break;
        }
      }
    }
  }
  if (hit) *hit = bi;
  return best;
}

int Scene::find(const std::string& label) const {
  for (size_t i = 0; i < boxes.size(); ++i)
    if (boxes[i].label == label) return int(i);
  return -1;
}

Scene make_indoor_scene() {
  Scene s;
  // Shell.
  add(s, {0, 0, -0.05}, {8, 6, 0}, pack_rgb(150, 110, 70), "floor");
  add(s, {0, 0, 3}, {8, 6, 3.05}, pack_rgb(230, 230, 225), "ceiling");
  add(s, {-0.05, 0, 0}, {0, 6, 3}, pack_rgb(200, 190, 170), "wall");
  add(s, {8, 0, 0}, {8.05, 6, 3}, pack_rgb(200, 190, 170), "wall");
  add(s, {0, -0.05, 0}, {8, 0, 3}, pack_rgb(180, 195, 200), "wall");
  add(s, {0, 6, 0}, {8, 6.05, 3}, pack_rgb(180, 195, 200), "wall");
  // Table with four legs.
  const uint32_t wood = pack_rgb(120, 80, 50);
  add(s, {2.6, 2.2, 0.72}, {4.4, 3.2, 0.76}, wood, "table");
  for (int i = 0; i < 4; ++i) {
    const double x = (i & 1) ? 4.29 : 2.65, y = (i & 2) ? 3.09 : 2.25;
    add(s, {x, y, 0}, {x + 0.06, y + 0.06, 0.72}, wood, "table");
  }
  // Desk with side panels, a back panel, and a display on it.
  const uint32_t grey = pack_rgb(95, 95, 105);
  add(s, {5.4, 5.0, 0.73}, {7.6, 5.8, 0.76}, grey, "desk");
  add(s, {5.4, 5.0, 0}, {5.45, 5.8, 0.73}, grey, "desk");
  add(s, {7.55, 5.0, 0}, {7.6, 5.8, 0.73}, grey, "desk");
  add(s, {5.45, 5.75, 0.3}, {7.55, 5.8, 0.73}, grey, "desk");
  const uint32_t black = pack_rgb(30, 30, 35);
  add(s, {6.0, 5.35, 0.95}, {7.0, 5.38, 1.55}, black, "display");
  add(s, {6.45, 5.38, 0.76}, {6.55, 5.45, 0.95}, black, "display");
  add(s, {6.3, 5.3, 0.76}, {6.7, 5.5, 0.78}, black, "display");
  // Chairs around the table and at the desk.
  add_chair(s, 3.1, 1.85, 0);
  add_chair(s, 3.9, 1.85, 0);
  add_chair(s, 3.5, 3.55, 1);
  add_chair(s, 2.25, 2.7, 2);
  add_chair(s, 6.5, 4.55, 0);
  // Shelf against the west wall, with books.
  const uint32_t shelf = pack_rgb(170, 140, 100);
  add(s, {0.05, 1.0, 0}, {0.45, 1.03, 2.0}, shelf, "shelf");
  add(s, {0.05, 2.97, 0}, {0.45, 3.0, 2.0}, shelf, "shelf");
  add(s, {0.05, 1.03, 0}, {0.08, 2.97, 2.0}, shelf, "shelf");
  for (int k = 0; k < 5; ++k) {
    const double z = 0.02 + 0.45 * k;
    add(s, {0.08, 1.03, z}, {0.45, 2.97, z + 0.03}, shelf, "shelf");
    if (k == 4) break;
    double y = 1.06;
    for (int b = 0; y < 2.85; ++b) {
      const uint64_t h = mix(uint64_t(k * 100 + b));
      const double w = 0.03 + 0.05 * unit(h), ht = 0.2 + 0.18 * unit(mix(h));
      const uint32_t c = pack_rgb(60 + uint32_t(h % 170), 60 + uint32_t((h >> 8) % 170),
                                  60 + uint32_t((h >> 16) % 170));
      add(s, {0.1, y, z + 0.03}, {0.38, y + w, z + 0.03 + ht}, c, "books");
      y += w + 0.01;
    }
  }
  // Cabinet in the south-east corner.
  add(s, {7.3, 0.3, 0}, {7.95, 1.5, 1.1}, pack_rgb(210, 210, 215), "cabinet");
  return s;
}

PointCloud scan_scene(const Scene& scene, const ScanOptions& o, std::vector<uint16_t>* labels) {
  std::vector<Vec3d> stations = o.stations;
  if (stations.empty()) stations = {{1.5, 1.5, 1.1}, {6.0, 2.5, 1.3}, {3.5, 4.8, 1.0}};
  PointCloud cloud;
  cloud.positions.resize(o.points);
  cloud.colors.resize(o.points);
  if (labels) labels->assign(o.points, 0);
  const size_t ns = stations.size();
  const double el_lo = -80.0, el_range = 165.0;
  const SceneIndex index(scene);
  // Station s gets points [first[s], first[s + 1]), first[s] = s * n / ns,
  // on a grid of naz[s] azimuths by nel[s] elevations.
  std::vector<size_t> first(ns + 1), naz(ns), nel(ns);
  for (size_t s = 0; s <= ns; ++s) first[s] = s * o.points / ns;
  for (size_t s = 0; s < ns; ++s) {
    const size_t count = std::max<size_t>(first[s + 1] - first[s], 1);
    naz[s] = std::max<size_t>(1, size_t(std::llround(std::sqrt(double(count) * 360.0 / el_range))));
    nel[s] = (count + naz[s] - 1) / naz[s];
  }

#pragma omp parallel for schedule(dynamic, 4096)
  for (int64_t gi = 0; gi < int64_t(o.points); ++gi) {
    const size_t i = size_t(gi);
    size_t st = std::min(ns - 1, i * ns / o.points);
    while (st > 0 && first[st] > i) --st;
    while (st + 1 < ns && first[st + 1] <= i) ++st;
    const size_t r = i - first[st];
    const size_t naz_s = naz[st], nel_s = nel[st];
    const uint64_t h = mix(o.seed * 0x1000193ull ^ mix(uint64_t(i)));
    const double ja = unit(h) - 0.5, je = unit(mix(h + 1)) - 0.5;
    const double el = (el_lo + (double(r / naz_s) + 0.5 + je) / double(nel_s) * el_range) * kPi / 180;
    const double az = (double(r % naz_s) + 0.5 + ja) / double(naz_s) * 2 * kPi;
    const Vec3d dir{std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
    const Vec3d& org = stations[st];
    int box = -1;
    double t = index.raycast(org, dir, &box);
    if (!std::isfinite(t)) t = 0;  // cannot happen in the closed room
    if (o.stray_probe > 0 && unit(mix(h + 5)) < o.stray_probe) {
      // Mixed pixel: a beam partly on the near surface, partly beyond.
      const double da = 0.3 * kPi / 180 * (unit(mix(h + 6)) < 0.5 ? 1 : -1);
      const double el2 = el + (unit(mix(h + 7)) < 0.5 ? da : 0), az2 = az + (el2 == el ? da : 0);
      const Vec3d d2{std::cos(el2) * std::cos(az2), std::cos(el2) * std::sin(az2), std::sin(el2)};
      const double t2 = index.raycast(org, d2);
      if (std::isfinite(t2) && std::abs(t2 - t) > 0.05) {
        const double near_t = std::min(t, t2), far_t = std::max(t, t2);
        t = near_t + (0.1 + 0.8 * unit(mix(h + 8))) * (far_t - near_t);
      }
    }
    // Gaussian range noise (Box-Muller).
    const double u1 = std::max(1e-12, unit(mix(h + 2))), u2 = unit(mix(h + 3));
    t += o.range_noise * std::sqrt(-2 * std::log(u1)) * std::cos(2 * kPi * u2);
    const Vec3d p{org[0] + t * dir[0], org[1] + t * dir[1], org[2] + t * dir[2]};
    cloud.positions[i] = Vec3f{float(p[0]), float(p[1]), float(p[2])};
    // Color: the box color, a 25 cm checker, a little per-point noise.
    const uint32_t base = box >= 0 ? scene.boxes[size_t(box)].color : 0;
    const int checker = (int(std::floor(p[0] * 4)) + int(std::floor(p[1] * 4)) +
                         int(std::floor(p[2] * 4))) & 1;
    const double f = (checker ? 1.0 : 0.82) * (0.96 + 0.08 * unit(mix(h + 4)));
    auto ch = [&](uint8_t v) { return uint32_t(std::clamp(v * f, 0.0, 255.0)); };
    cloud.colors[i] = pack_rgb(ch(red(base)), ch(green(base)), ch(blue(base)));
    if (labels) (*labels)[i] = uint16_t(std::max(0, box));
  }
  return cloud;
}

Camera demo_view(char which, int width, int height) {
  if (which == 'B' || which == 'b')
    return look_at({4.6, 3.6, 1.6}, {6.6, 5.4, 0.9}, {0, 0, 1}, 60, width, height);
  return look_at({0.9, 0.7, 1.7}, {5.0, 4.2, 0.5}, {0, 0, 1}, 60, width, height);
}

std::vector<uint8_t> true_occluded(const Scene& scene, const PointCloud& cloud,
                                   const Camera& camera, double eps) {
  std::vector<uint8_t> out(cloud.size(), 0);
  const Vec3d e = camera.eye();
  const SceneIndex index(scene);
#pragma omp parallel for schedule(dynamic, 4096)
  for (int64_t gi = 0; gi < int64_t(cloud.size()); ++gi) {
    const Vec3f q = cloud.positions[size_t(gi)];
    const Vec3d d{cloud.offset[0] + q.x - e[0], cloud.offset[1] + q.y - e[1],
                  cloud.offset[2] + q.z - e[2]};
    const double dist = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(dist > 0)) continue;
    const double t = index.raycast(e, {d[0] / dist, d[1] / dist, d[2] / dist});
    out[size_t(gi)] = t < dist - eps ? 1 : 0;
  }
  return out;
}

}  // namespace ssvis
