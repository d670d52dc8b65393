// The built-in scene: its scanner and its ground truth, and how the rules do
// against that truth.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"

using namespace ssvis;

TEST(Scene, RaycastHitsTheNearestBox) {
  Scene s;
  s.boxes.push_back({{2, -1, -1}, {3, 1, 1}, 0, "near"});
  s.boxes.push_back({{5, -1, -1}, {6, 1, 1}, 0, "far"});
  int hit = -1;
  EXPECT_DOUBLE_EQ(s.raycast({0, 0, 0}, {1, 0, 0}, &hit), 2.0);
  EXPECT_EQ(hit, 0);
  EXPECT_TRUE(std::isinf(s.raycast({0, 0, 0}, {-1, 0, 0}, &hit)));
  EXPECT_EQ(hit, -1);
  EXPECT_DOUBLE_EQ(s.raycast({2.5, 0, 0}, {1, 0, 0}), 0.5) << "from inside: the far side";
}

// The index gives Scene::raycast's distance and box to the bit: random rays
// from inside and outside the room, rays along the axes and the faces'
// planes (d[a] = 0, origins on a face), from the corners of boxes, ties
// between boxes that share a face, and rays it hands to the plain loop (not
// finite, tiny components). On scenes of 0, 1, 170 (the room) and 301
// boxes, and on boxes that are inverted, infinite or NaN.
TEST(Scene, IndexHitsWhatTheSceneHits) {
  uint64_t state = 12345;
  auto next = [&] {  // xorshift64*, [0, 1)
    state ^= state >> 12, state ^= state << 25, state ^= state >> 27;
    return double((state * 0x2545f4914f6cdd1dull) >> 11) * 0x1p-53;
  };
  auto check = [&](const Scene& s, int rays, size_t& hits) {
    const SceneIndex index(s);
    EXPECT_LE(index.depth(), 48);
    const std::vector<double> special = {0.0, -0.0, 1.0, -1.0, 1e-300, 1e-310, INFINITY, NAN};
    for (int r = 0; r < rays; ++r) {
      Vec3d o, d;
      const int kind = r % 6;
      for (size_t a = 0; a < 3; ++a) o[a] = -1 + 10 * next(), d[a] = next() - 0.5;
      if (kind == 1 && !s.boxes.empty()) {  // from a box's corner or face, toward another's
        const SceneBox& b = s.boxes[size_t(next() * double(s.boxes.size()))];
        const SceneBox& c = s.boxes[size_t(next() * double(s.boxes.size()))];
        for (size_t a = 0; a < 3; ++a) o[a] = next() < 0.5 ? b.min[a] : b.max[a], d[a] = c.max[a] - o[a];
      }
      if (kind == 2) d[size_t(r / 6 % 3)] = 0;  // in a plane
      if (kind == 3) d = {0, 0, 0}, d[size_t(r / 6 % 3)] = next() < 0.5 ? 1 : -1;  // along an axis
      if (kind == 4 && !s.boxes.empty()) {  // along a face's plane, from on it
        const SceneBox& b = s.boxes[size_t(next() * double(s.boxes.size()))];
        const size_t a = size_t(r / 6 % 3);
        o[a] = next() < 0.5 ? b.min[a] : b.max[a], d[a] = 0;
      }
      if (kind == 5) d[size_t(r / 6 % 3)] = special[size_t(r / 18) % special.size()];
      if (kind == 5 && r % 7 == 0) o[size_t(r % 3)] = special[size_t(r / 7) % special.size()];
      int want = -2, got = -3;
      const double tw = s.raycast(o, d, &want), tg = index.raycast(o, d, &got);
      ASSERT_EQ(want, got) << r;
      if (std::isnan(tw)) {
        ASSERT_TRUE(std::isnan(tg)) << r;
      } else {
        ASSERT_EQ(tw, tg) << r;
      }
      hits += want >= 0;
    }
  };
  size_t hits = 0;
  check(Scene{}, 100, hits);
  EXPECT_EQ(hits, 0u);
  Scene one;
  one.boxes.push_back({{2, 2, 2}, {3, 3, 3}, 0, "one"});
  check(one, 3000, hits);
  EXPECT_GT(hits, 0u);
  hits = 0;
  const Scene room = make_indoor_scene();
  check(room, 60000, hits);
  EXPECT_GT(hits, 20000u);
  // Many small boxes on a lattice, touching faces (ties), some repeated.
  Scene grid;
  for (int i = 0; i < 300; ++i) {
    const double x = i % 10, y = i / 10 % 10, z = i / 100;
    grid.boxes.push_back({{x, y, z}, {x + 1, y + 1, z + (i % 4 ? 1 : 0.5)}, 0, "cell"});
  }
  grid.boxes.push_back(grid.boxes[17]);
  hits = 0;
  check(grid, 60000, hits);
  EXPECT_GT(hits, 20000u);
  // Boxes with min > max on an axis (the slab test takes them as the box
  // between, and misses them along that axis), with infinite bounds, and
  // with a NaN bound (the index then takes the boxes in order).
  // Apart, so that a node bounds little else.
  Scene odd;
  for (int i = 0; i < 8; ++i) {
    const double x = 1 + 2 * (i % 4), y = 1 + 4 * (i / 4);
    odd.boxes.push_back({{x, y, 1}, {x + 0.5, y + 0.5, 1.5}, 0, "cube"});
  }
  odd.boxes.push_back({{4, 3, 2}, {3, 4, 1}, 0, "inverted"});
  odd.boxes.push_back({{8.5, 3, -INFINITY}, {9, 3.5, INFINITY}, 0, "pillar"});
  hits = 0;
  check(odd, 30000, hits);
  EXPECT_GT(hits, 3000u);
  odd.boxes.push_back({{6, 3, NAN}, {6.5, 3.5, 1}, 0, "nan"});
  check(odd, 30000, hits);
  // Rays that reach an inverted box or a NaN one only where no other box
  // lies: a hierarchy that bounded them by min and max, or skipped the NaN
  // axis, would miss them.
  for (const SceneBox& other : {SceneBox{{11, 3, 0}, {10, 4, 1}, 0, "inverted"},
                                SceneBox{{5, 5, NAN}, {6, 6, 1}, 0, "nan"}}) {
    Scene two;
    two.boxes.push_back({{0, 0, 0}, {1, 1, 1}, 0, "cube"});
    two.boxes.push_back(other);
    const SceneIndex index2(two);
    const double n = std::sqrt(1 + 1e-4);
    for (const auto& [o, d] : {std::pair<Vec3d, Vec3d>{{10.5, 0, 0.5}, {0.01 / n, 1 / n, 0}},
                               std::pair<Vec3d, Vec3d>{{5.5, 5.5, 10}, {0, 0, -1}},
                               std::pair<Vec3d, Vec3d>{{5.5, 5.5, -30}, {0, 0, 1}},
                               std::pair<Vec3d, Vec3d>{{0, 5.5, -5}, {1, 0, 0}}}) {
      int want = -2, got = -3;
      const double tw = two.raycast(o, d, &want);
      EXPECT_EQ(tw, index2.raycast(o, d, &got)) << other.label;
      EXPECT_EQ(want, got) << other.label;
    }
    int hit = -1;
    EXPECT_TRUE(std::isfinite(two.raycast(other.label == "nan" ? Vec3d{5.5, 5.5, 10} : Vec3d{10.5, 0, 0.5},
                                          other.label == "nan" ? Vec3d{0, 0, -1} : Vec3d{0.01 / n, 1 / n, 0}, &hit)));
    EXPECT_EQ(hit, 1) << other.label << ": the ray reaches it";
  }
  // Rays from inside the lattice along its planes: ties at shared faces.
  const SceneIndex index(grid);
  for (int r = 0; r < 3000; ++r) {
    const Vec3d o{double(r % 10), double(r / 10 % 10) + 0.5, 1.5};
    const Vec3d d{1, 0, 0};
    int want = -2, got = -3;
    ASSERT_EQ(grid.raycast(o, d, &want), index.raycast(o, d, &got));
    ASSERT_EQ(want, got);
  }
}

TEST(Scene, ScanIsExactInCountDeterministicAndOnTheSurfaces) {
  const Scene s = make_indoor_scene();
  ScanOptions o;
  o.points = 20011;
  o.range_noise = 0;
  o.stray_probe = 0;
  std::vector<uint16_t> labels;
  const PointCloud a = scan_scene(s, o, &labels);
  const PointCloud b = scan_scene(s, o);
  ASSERT_EQ(a.size(), 20011u);
  ASSERT_TRUE(a.has_color());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.positions[i].x, b.positions[i].x);
    // Every point lies on (the surface of) the box it is labelled with.
    const SceneBox& bx = s.boxes[labels[i]];
    const Vec3f p = a.positions[i];
    const double q[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; ++k) {
      ASSERT_GE(q[k], bx.min[size_t(k)] - 1e-4) << i;
      ASSERT_LE(q[k], bx.max[size_t(k)] + 1e-4) << i;
    }
  }
  o.seed = 2;
  const PointCloud c = scan_scene(s, o);
  size_t same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a.positions[i].x == c.positions[i].x;
  EXPECT_LT(same, a.size() / 2) << "another seed gives another scan";
}

TEST(Scene, StrayPointsFloatNearEdges) {
  // With mixed pixels on, a small share of the points leaves every surface.
  const Scene s = make_indoor_scene();
  ScanOptions o;
  o.points = 200000;
  o.range_noise = 0;
  auto off_surface = [&](const PointCloud& c) {
    size_t n = 0;
    for (const Vec3f& p : c.positions) {
      bool on = false;
      for (const SceneBox& b : s.boxes)
        on = on || (p.x >= b.min[0] - 1e-4 && p.x <= b.max[0] + 1e-4 && p.y >= b.min[1] - 1e-4 &&
                    p.y <= b.max[1] + 1e-4 && p.z >= b.min[2] - 1e-4 && p.z <= b.max[2] + 1e-4);
      n += !on;
    }
    return n;
  };
  o.stray_probe = 0;
  EXPECT_EQ(off_surface(scan_scene(s, o)), 0u);
  o.stray_probe = 0.05;
  const size_t strays = off_surface(scan_scene(s, o));
  EXPECT_GT(strays, 20u);
  EXPECT_LT(strays, o.points / 100) << "a small share";
}

TEST(Scene, TrueOcclusionOfAPointBehindABox) {
  Scene s;
  s.boxes.push_back({{2, -1, -1}, {3, 1, 1}, 0, "wall"});
  PointCloud c;
  c.positions = {{4, 0, 0}, {2, 0, 0}, {4, 5, 0}};
  const Camera cam = look_at({0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 90, 8, 8);
  const auto occ = true_occluded(s, c, cam);
  EXPECT_EQ(occ, (std::vector<uint8_t>{1, 0, 0}));
}

// Against the generator's true surfaces, on both demo views at the demo's
// size and density: `none` leaves every occluded point visible; every rule
// with its default parameter removes most of them (at least 70%) while
// removing few visible points (at most 5%; 8% for fixed). Visible points that are removed
// lie mostly where a sparse surface is seen through a slot between nearer
// ones (the floor under the table): the sector test cannot tell such a slot
// from a gap in a surface.
TEST(Scene, RulesRemoveMostSeeThroughPoints) {
  const Scene s = make_indoor_scene();
  ScanOptions so;
  so.points = 1000000;
  const PointCloud cloud = scan_scene(s, so);
  Renderer r(cloud);
  for (char view : {'A', 'B'}) {
    const Camera cam = demo_view(view, 1024, 1024);
    const auto truth = true_occluded(s, cloud, cam);
    for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
      RenderOptions o;
      o.method = m;
      o.winners = true;  // scored point by point
      const Frame& f = r.render(cam, o);
      size_t occluded = 0, see_through = 0, visible = 0, wrong = 0;
      const auto& idx = r.points().index.data;
      for (size_t i = 0; i < idx.size(); ++i) {
        if (idx[i] == kNoPoint) continue;
        if (truth[idx[i]]) {
          ++occluded;
          see_through += f.mask.data[i] == kMaskKept;
        } else {
          ++visible;
          wrong += f.mask.data[i] == kMaskRemoved;
        }
      }
      ASSERT_GT(occluded, 500u) << "the view must show see-through points";
      const double st = double(see_through) / double(occluded), wr = double(wrong) / double(visible);
      std::printf("view %c %-8s see-through %5.1f%%  wrong removals %5.2f%%\n", view,
                  method_name(m), 100 * st, 100 * wr);
      if (m == Method::None) {
        EXPECT_EQ(see_through, occluded);
        EXPECT_EQ(wrong, 0u);
      } else {
        EXPECT_LT(st, 0.3) << view << " " << method_name(m) << ": see-through " << st;
        // One level for the whole image is too large where points are dense.
        EXPECT_LT(wr, m == Method::Fixed ? 0.08 : 0.05) << view << " " << method_name(m) << ": wrong removals " << wr;
      }
    }
  }
}
