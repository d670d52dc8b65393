// Per-stage tests on tiny inputs with answers computed by hand.
#include <gtest/gtest.h>

#include <omp.h>

#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <set>
#include <thread>

#include "cpu/steal.hpp"
#include "helpers.hpp"
#include "ssvis/error.hpp"
#include "ssvis/render.hpp"
#include "ssvis/scene.hpp"
#include "ssvis/stages.hpp"

using namespace ssvis;
using ssvis::test::add_plane;
using ssvis::test::axis_camera;
using ssvis::test::random_cube;
using ssvis::test::expect_sums_exactly;
using ssvis::test::PixelSum;
using ssvis::test::plain_occlusion_sum;

namespace {

// A projection's keys, rebuilt from its depth and index images (the key
// image itself is all UINT64_MAX after the stage): what tests compare.
std::vector<uint64_t> keys_of(const PointImage& p) {
  std::vector<uint64_t> k(p.index.size(), UINT64_MAX);
  for (size_t i = 0; i < k.size(); ++i)
    if (p.index.data[i] != kNoPoint) k[i] = uint64_t(std::bit_cast<uint32_t>(p.depth.data[i])) << 32 | p.index.data[i];
  return k;
}

}  // namespace

// ---- project

TEST(Project, OnePointLandsOnItsPixel) {
  // u = 100 * 0.1 / 2 + 50 = 55, v = 100 * -0.2 / 2 + 50 = 40.
  PointCloud c;
  c.positions = {{0.1f, -0.2f, 2.0f}};
  PointImage img;
  ProjectStats st;
  project(c, axis_camera(100, 100, 100), img, &st);
  EXPECT_EQ(img.index.at(55, 40), 0u);
  EXPECT_FLOAT_EQ(img.depth.at(55, 40), 2.0f);
  EXPECT_EQ(st.pixels, 1u);
  EXPECT_EQ(st.projected, 1u);
  size_t filled = 0;
  for (uint32_t i : img.index.data) filled += i != kNoPoint;
  EXPECT_EQ(filled, 1u);
}

TEST(Project, OffsetIsApplied) {
  // A georeferenced point: world (589500.1, 4.2e6 - 0.2, 102) seen from a
  // camera at (589500, 4.2e6, 100).
  PointCloud c;
  c.offset = {589500.0, 4200000.0, 100.0};
  c.positions = {{0.1f, -0.2f, 2.0f}};
  Camera cam = axis_camera(100, 100, 100);
  for (int r = 0; r < 3; ++r) cam.world_to_camera[r * 4 + 3] = -c.offset[r];
  PointImage img;
  project(c, cam, img);
  EXPECT_EQ(img.index.at(55, 40), 0u);
}

TEST(Project, NearerOfTwoPointsWins) {
  PointCloud c;
  c.positions = {{0, 0, 3.0f}, {0, 0, 2.0f}, {0, 0, 4.0f}};
  PointImage img;
  project(c, axis_camera(10, 10, 10), img);
  EXPECT_EQ(img.index.at(5, 5), 1u);
  EXPECT_FLOAT_EQ(img.depth.at(5, 5), 2.0f);
}

TEST(Project, TiesGoToTheLowestIndex) {
  PointCloud c;
  c.positions = {{0.01f, 0, 2.0f}, {0, 0, 2.0f}, {0.02f, 0, 2.0f}};
  PointImage img;
  project(c, axis_camera(10, 10, 10), img);
  EXPECT_EQ(img.index.at(5, 5), 0u);
}

TEST(Project, CullsBehindNearOutsideAndNonFinite) {
  PointCloud c;
  c.positions = {{0, 0, -1.0f}, {0, 0, 0.0f},  {100, 0, 1.0f},
                 {0, 0, NAN},   {INFINITY, 0, 1}, {0, 0, 1.0f}};
  PointImage img;
  ProjectStats st;
  project(c, axis_camera(10, 10, 10), img, &st);
  EXPECT_EQ(st.culled, 5u);
  EXPECT_EQ(st.projected, 1u);
  EXPECT_EQ(img.index.at(5, 5), 5u);
}

TEST(Project, PointsOnTheImageBorder) {
  // u exactly W is outside; u just below W is the last column.
  PointCloud c;
  c.positions = {{0.5f, 0, 1.0f}, {0.4999f, 0, 1.0f}, {-0.5f, -0.5f, 1.0f}};
  PointImage img;
  ProjectStats st;
  project(c, axis_camera(10, 10, 10), img, &st);
  EXPECT_EQ(st.culled, 1u);
  EXPECT_EQ(img.index.at(9, 5), 1u);
  EXPECT_EQ(img.index.at(0, 0), 2u);
}

TEST(Project, SameResultForAnyThreadCount) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1, 1), z(1, 3);
  PointCloud c;
  for (int i = 0; i < 200000; ++i) c.positions.push_back({u(rng), u(rng), std::round(z(rng) * 4) / 4});
  PointImage a, b;
  set_thread_count(1);
  project(c, axis_camera(64, 64, 40), a);
  set_thread_count(2);
  project(c, axis_camera(64, 64, 40), b);
  set_thread_count(0);
  EXPECT_EQ(keys_of(a), keys_of(b));
}

// Projects c with batches on each of `counts` threads and expects the keys
// and counts of one thread without batches; check(image, threads) after
// each. Returns the reference's counts.
template <class Check>
ProjectStats expect_batched_keys(const PointCloud& c, const PointBatches& batches, const Camera& cam,
                                 std::initializer_list<int> counts, Check check) {
  PointImage ref;
  ProjectStats rs;
  set_thread_count(1);
  project(c, cam, ref, &rs);
  for (int threads : counts) {
    set_thread_count(threads);
    PointImage p;
    ProjectStats ps;
    project(c, cam, p, &ps, &batches);
    EXPECT_EQ(keys_of(p), keys_of(ref)) << threads << " threads";
    EXPECT_EQ(ps.projected, rs.projected);
    EXPECT_EQ(ps.culled, rs.culled);
    EXPECT_EQ(ps.pixels, rs.pixels);
    check(p, threads);
  }
  set_thread_count(0);
  return rs;
}

// Threads own bands of rows and batches are assigned by the rows their
// boxes can reach: with the camera inside the cloud (boxes that straddle
// the eye plane reach every row) and odd thread counts, the keys are those
// of one thread without batches.
TEST(Project, BandsAndBatchesChangeNothing) {
  const PointCloud c = random_cube(120000, -2, 2, 11, true);
  const PointBatches batches = make_batches(c, 256);
  const Camera cam = look_at({0.1, 0.2, 0.3}, {1, 0.5, 2}, {0, -1, 0}, 90, 97, 61);
  const ProjectStats rs = expect_batched_keys(c, batches, cam, {1, 2, 3, 5}, [](const PointImage&, int) {});
  EXPECT_GT(rs.pixels, 3000u);
}

// A small object in a large image: the rows that no batch reaches are
// resolved without their keys (depth 0, no point), the others as usual;
// frame after frame in the same buffers, the camera moving the object over
// rows that were left out before, on 1 and 2 threads: the keys of one
// thread without batches, and the key image clear after each frame.
TEST(Project, RowsNoBatchReachesAreEmpty) {
  PointCloud c = random_cube(20000, -0.3f, 0.3f, 4, true);
  for (Vec3f& p : c.positions) p.z += 4;
  const PointBatches batches = make_batches(c, 256);
  for (int threads : {1, 2}) {
    PointImage p;
    for (double dy : {-1.2, 0.0, 1.1, -0.4}) {
      SCOPED_TRACE(std::to_string(threads) + " threads, object at " + std::to_string(dy));
      Camera cam = axis_camera(150, 120, 120);
      cam.cy += dy * 120 / 4;  // the object's rows move by dy / 4 of the focal length
      set_thread_count(1);
      PointImage ref;
      project(c, cam, ref);
      set_thread_count(threads);
      project(c, cam, p, nullptr, &batches);
      set_thread_count(0);
      EXPECT_EQ(keys_of(p), keys_of(ref));
      EXPECT_EQ(p.depth.data, ref.depth.data);  // 0 where no point, on the rows left out too
      EXPECT_EQ(p.index.data, ref.index.data);
      size_t unreached = 0, reached = 0;
      for (int y = 0; y < cam.height; ++y) (p.row_units[size_t(y)] == 0 ? unreached : reached) += 1;
      EXPECT_GT(unreached, 30u);
      EXPECT_GT(reached, 20u);
      EXPECT_TRUE(std::all_of(p.key.data.begin(), p.key.data.end(), [](uint64_t k) { return k == UINT64_MAX; }));
    }
  }
}

// The bands follow the time each took per point last frame (band_rate);
// the keys do not.
TEST(Project, MeasuredRatesMoveTheBandsNotTheResult) {
  const PointCloud c = random_cube(120000, -2, 2, 11, true);
  const PointBatches batches = make_batches(c, 256);
  const Camera cam = look_at({0.1, 0.2, 0.3}, {1, 0.5, 2}, {0, -1, 0}, 90, 97, 61);
  set_thread_count(3);
  PointImage fresh, p;
  project(c, cam, fresh, nullptr, &batches);  // a first frame: rows unweighted
  project(c, cam, p, nullptr, &batches);
  ASSERT_EQ(p.band_rate.size(), 3u);  // measured
  for (double r : p.band_rate) {
    EXPECT_GE(r, 0.25);
    EXPECT_LE(r, 4.0);
  }
  ASSERT_EQ(p.band_rows, fresh.band_rows);
  // The first band's rows 4 times as costly as the others: both
  // boundaries move up (the first band takes a quarter of its rows' share,
  // the second band the rest of them), and the last band grows.
  p.band_rate = {4.0, 1.0, 1.0};
  project(c, cam, p, nullptr, &batches);
  EXPECT_LT(p.band_rows[1], fresh.band_rows[1]);
  EXPECT_LT(p.band_rows[2], fresh.band_rows[2]);
  EXPECT_EQ(keys_of(p), keys_of(fresh));
  EXPECT_EQ(p.depth.data, fresh.depth.data);
  EXPECT_EQ(p.index.data, fresh.index.data);
  // Another thread count: the rates start over.
  set_thread_count(2);
  PointImage fresh2;
  project(c, cam, fresh2, nullptr, &batches);
  p.band_rate = {4.0, 0.25, 1.0};
  project(c, cam, p, nullptr, &batches);
  EXPECT_EQ(p.band_rows, fresh2.band_rows);
  EXPECT_EQ(keys_of(p), keys_of(fresh));
  set_thread_count(0);
}

namespace {

// Sets whether the 16-lane (AVX-512) paths run, and restores the default
// when a test ends.
struct WideSimd {
  explicit WideSimd(bool allowed) { allow_wide_simd(allowed); }
  ~WideSimd() { allow_wide_simd(true); }
};

// Equal to the last bit (NaNs and signed zeros included, where == is not).
bool same_bits(float a, float b) { return std::bit_cast<uint32_t>(a) == std::bit_cast<uint32_t>(b); }
template <class Vector>
bool same_bits(const Vector& x, const Vector& y) {
  // (memcmp of empty vectors: their data() may be null, which memcmp may not take)
  return x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0);
}

// Random boxes (min x y z, max x y z) beside, around and in front of the
// camera of BoxTests, with points in them: its 8 corners, then `n` within.
struct BoxTests {
  std::mt19937 rng;
  std::uniform_real_distribution<float> c{-3, 3}, e{0.01f, 1.5f}, f{0, 1};
  Camera cam = look_at({0, 0, 0}, {0.3, 0.2, 1}, {0, -1, 0}, 80, 120, 90);
  ViewTransform view = view_transform(PointCloud{}, cam);
  explicit BoxTests(unsigned seed) : rng(seed) {}
  std::array<float, 6> box(float dz) {
    const float x = c(rng), y = c(rng), z = c(rng) + dz, s = e(rng);
    return {x, y, z, x + s, y + s * f(rng), z + s};
  }
  PointCloud points(const std::array<float, 6>& b, int n) {
    PointCloud pts;
    for (int i = 0; i < 8; ++i)
      pts.positions.push_back({b[(i & 1) ? 3 : 0], b[(i & 2) ? 4 : 1], b[(i & 4) ? 5 : 2]});
    for (int i = 0; i < n; ++i)
      pts.positions.push_back({b[0] + (b[3] - b[0]) * f(rng), b[1] + (b[4] - b[1]) * f(rng), b[2] + (b[5] - b[2]) * f(rng)});
    return pts;
  }
};

}  // namespace

// box_rows is conservative: every point of a box that lands on the image
// lands on one of the box's rows.
TEST(Project, BoxRowsHoldEveryPointOfTheBox) {
  BoxTests t(5);
  size_t landed = 0;
  for (int b = 0; b < 400; ++b) {
    const std::array<float, 6> box = t.box(0);
    int lo = 0, hi = 0;
    box_rows(box, t.view, t.cam.height, lo, hi);
    PointImage img;
    project(t.points(box, 300), t.cam, img);
    for (int row = 0; row < t.cam.height; ++row)
      for (int col = 0; col < t.cam.width; ++col)
        if (img.index.at(col, row) != kNoPoint) {
          ++landed;
          ASSERT_TRUE(row >= lo && row <= hi) << "box " << b << ": row " << row << " outside " << lo << ".." << hi;
        }
  }
  EXPECT_GT(landed, 5000u);
}

// box_inside is conservative: every point of a box it passes lands on the
// image, and it passes many boxes in front of the camera.
TEST(Project, BoxInsideHoldsOnlyBoxesWhosePointsAllLand) {
  BoxTests t(6);
  int inside = 0;
  for (int b = 0; b < 600; ++b) {
    const std::array<float, 6> box = t.box(3);
    if (!box_inside(box, t.view)) continue;
    ++inside;
    PointImage img;
    ProjectStats st;
    project(t.points(box, 200), t.cam, img, &st);
    ASSERT_EQ(st.culled, 0u) << "box " << b;
  }
  EXPECT_GT(inside, 30);
}

// n points uniform in x, y in [-half, half] and z in [2, 4], in Morton order.
PointCloud morton_slab(int n, float half, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-half, half), z(2, 4);
  PointCloud c;
  for (int i = 0; i < n; ++i) c.positions.push_back({u(rng), u(rng), z(rng)});
  sort_morton(c);
  return c;
}

// Units wholly inside the view and a thread's band skip the per-point tests;
// a batch that holds a non-finite point never does. With many such units,
// non-finite points among them and several thread counts, the keys are
// those of one thread without batches.
TEST(Project, UntestedUnitsGiveTheTestedKeys) {
  PointCloud c = morton_slab(60000, 1, 8);
  c.positions[777] = {NAN, 0.1f, 3.0f};  // inside a batch that is otherwise in view
  c.positions[20000] = {0.2f, INFINITY, 3.0f};
  c.positions[31000].z = -1.0f;  // behind the eye: that batch is tested
  const PointBatches batches = make_batches(c, 256);
  EXPECT_EQ(batches.finite[777 / 256], 0);
  EXPECT_EQ(batches.finite[20000 / 256], 0);
  EXPECT_EQ(batches.finite[0], 1);
  auto many_untested = [](const PointImage& p, int threads) {
    size_t untested = 0;
    for (const auto& unit : p.units) untested += size_t(unit[4]);
    EXPECT_GT(untested, p.units.size() / 4) << threads << " threads";
  };
  const ProjectStats rs = expect_batched_keys(c, batches, axis_camera(90, 70, 60), {1, 2, 3}, many_untested);
  EXPECT_GE(rs.culled, 2u);
}

// A batch that crosses the view's edge is split into its finer runs: their
// bounds hold their points and make up the batch's; the units then include
// finer runs, some wholly inside (untested) and some skipped; and the keys
// are those of one thread without batches.
TEST(Project, EdgeBatchesSplitIntoFinerRuns) {
  PointCloud c = morton_slab(80003, 4, 9);
  c.positions[5000] = {NAN, 0.0f, 3.0f};
  const PointBatches batches = make_batches(c, 1000);  // finer runs of 125
  ASSERT_EQ(batches.fine_size, 125u);
  ASSERT_EQ(batches.fine_bounds.size(), batches.bounds.size() * kFineRuns);
  EXPECT_EQ(batches.fine_finite[5000 / 125], 0);
  EXPECT_EQ(batches.fine_finite[5000 / 125 + 1], 1);
  for (size_t b = 0; b < batches.bounds.size(); ++b) {
    std::array<float, 6> all{INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (size_t f = 0; f < kFineRuns; ++f) {
      const auto& fb = batches.fine_bounds[b * kFineRuns + f];
      for (size_t k = 0; k < 3; ++k) {
        all[k] = std::min(all[k], fb[k]);
        all[k + 3] = std::max(all[k + 3], fb[k + 3]);
      }
      for (size_t i = b * 1000 + f * 125; i < std::min(c.size(), b * 1000 + (f + 1) * 125); ++i) {
        const Vec3f p = c.positions[i];
        if (!std::isfinite(p.x)) continue;
        ASSERT_TRUE(p.x >= fb[0] && p.y >= fb[1] && p.z >= fb[2] && p.x <= fb[3] && p.y <= fb[4] && p.z <= fb[5])
            << "point " << i;
      }
    }
    ASSERT_EQ(all, batches.bounds[b]) << "batch " << b;
  }
  const Camera cam = axis_camera(90, 70, 60);
  const ProjectStats rs = expect_batched_keys(c, batches, cam, {1, 2, 3}, [&](const PointImage& p, int threads) {
    size_t finer = 0, finer_untested = 0, points = 0;
    for (const auto& unit : p.units) {
      const bool is_finer = unit[1] - unit[0] <= 125;
      finer += is_finer;
      finer_untested += is_finer && unit[4];
      points += size_t(unit[1] - unit[0]);
    }
    EXPECT_GT(finer, 20u) << threads << " threads";
    EXPECT_GT(finer_untested, 5u) << threads << " threads";
    if (threads == 1) {  // finer runs out of view are skipped: fewer points than the batches in view hold
      size_t in_view = 0;
      for (size_t b = 0; b < batches.bounds.size(); ++b)
        if (box_in_view(batches.bounds[b], view_transform(c, cam)))
          in_view += std::min(c.size(), (b + 1) * 1000) - b * 1000;
      EXPECT_LT(points, in_view);
    }
  });
  EXPECT_GT(rs.projected, 5000u);
}

// Batches made without their finer runs (as the GL backend makes them) are
// projected whole: more points tested one by one, the same keys.
TEST(Project, BatchesWithoutFinerRunsGiveTheSameKeys) {
  PointCloud c = morton_slab(80003, 4, 9);
  const PointBatches whole = make_batches(c, 1000, false), split = make_batches(c, 1000);
  EXPECT_TRUE(whole.fine_bounds.empty());
  EXPECT_EQ(whole.bounds, split.bounds);
  EXPECT_EQ(whole.finite, split.finite);
  const Camera cam = axis_camera(90, 70, 60);
  auto tested = [](const PointImage& p) {
    size_t n = 0;
    for (const auto& unit : p.units) n += unit[4] ? 0 : size_t(unit[1] - unit[0]);
    return n;
  };
  size_t tested_whole = 0;
  expect_batched_keys(c, whole, cam, {1, 2}, [&](const PointImage& p, int threads) {
    for (const auto& unit : p.units) EXPECT_EQ(unit[0] % 1000, 0) << "a whole batch, " << threads << " threads";
    tested_whole = tested(p);
  });
  PointImage p;
  project(c, cam, p, nullptr, &split);
  EXPECT_LT(tested(p), tested_whole);
}

// make_batches groups kGroupRuns batches under the union of their boxes
// (finite where each of them is). project() skips a group out of view
// without its batches' tests and takes the batches of a group wholly inside
// without their view tests: the units, and so the keys, are those of the
// same batches without groups, on views where groups fall out of view,
// wholly inside and across the edges.
TEST(Project, GroupsOfBatchesGiveTheSameUnits) {
  PointCloud c = morton_slab(80003, 4, 9);
  c.positions[5000] = {NAN, 0.0f, 3.0f};
  c.positions[60000].y = INFINITY;  // its group's box bounds nothing
  const PointBatches grouped = make_batches(c, 256);
  ASSERT_EQ(grouped.group_bounds.size(), (grouped.bounds.size() + kGroupRuns - 1) / kGroupRuns);
  ASSERT_EQ(grouped.group_finite.size(), grouped.group_bounds.size());
  for (size_t g = 0; g < grouped.group_bounds.size(); ++g) {
    std::array<float, 6> all{INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    uint8_t finite = 1;
    for (size_t b = g * kGroupRuns; b < std::min(grouped.bounds.size(), (g + 1) * kGroupRuns); ++b) {
      for (size_t k = 0; k < 3; ++k) {
        all[k] = std::min(all[k], grouped.bounds[b][k]);
        all[k + 3] = std::max(all[k + 3], grouped.bounds[b][k + 3]);
      }
      finite &= grouped.finite[b];
    }
    EXPECT_EQ(grouped.group_bounds[g], all) << "group " << g;
    EXPECT_EQ(grouped.group_finite[g], finite) << "group " << g;
  }
  EXPECT_EQ(grouped.group_finite[5000 / 256 / kGroupRuns], 0);
  EXPECT_EQ(grouped.group_finite[0], 1);
  PointBatches plain = grouped;
  plain.group_bounds.clear(), plain.group_finite.clear();
  size_t out = 0, inside = 0;
  for (const Camera& cam : {axis_camera(90, 70, 60), look_at({0.5, 0.5, -1}, {2, 1, 3}, {0, -1, 0}, 40, 64, 48),
                            look_at({0.3, 0.2, -12}, {0, 0, 3}, {0, -1, 0}, 32, 90, 70)}) {
    const ViewTransform v = view_transform(c, cam);
    for (size_t g = 0; g < grouped.group_bounds.size(); ++g) {
      const bool in = group_in_view(grouped.group_bounds[g], v);
      out += !in;
      inside += in && grouped.group_finite[g] && box_inside(grouped.group_bounds[g], v);
    }
    for (int threads : {1, 2}) {
      set_thread_count(threads);
      PointImage a, b;
      project(c, cam, a, nullptr, &grouped);
      project(c, cam, b, nullptr, &plain);
      EXPECT_EQ(a.units, b.units) << threads << " threads";
      EXPECT_EQ(keys_of(a), keys_of(b)) << threads << " threads";
    }
    set_thread_count(0);
  }
  EXPECT_GT(out, 4u);
  EXPECT_GT(inside, 5u);
}

// group_in_view is false only where box_in_view is false for every box
// within: random boxes about the view's edges and the near plane, and random
// boxes within them; false for an empty box, true for an infinite one.
TEST(Project, GroupInViewHoldsEveryBoxWithin) {
  const ViewTransform v = view_transform(PointCloud{}, look_at({1, 2, 3}, {1.5, 2.2, 5}, {0, -1, 0}, 50, 80, 60));
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> centre(-6, 10), size(0, 1), part(0, 1);
  size_t out = 0;
  for (int i = 0; i < 200000; ++i) {
    std::array<float, 6> box;
    for (size_t k = 0; k < 3; ++k) {
      const float a = centre(rng), e = size(rng) * size(rng) * 2;
      box[k] = a, box[k + 3] = a + e;
    }
    std::array<float, 6> sub;
    for (size_t k = 0; k < 3; ++k) {
      const float a = box[k] + part(rng) * (box[k + 3] - box[k]);
      sub[k] = a, sub[k + 3] = a + part(rng) * (box[k + 3] - a);
    }
    if (group_in_view(box, v)) continue;
    ++out;
    ASSERT_FALSE(box_in_view(box, v)) << i;
    ASSERT_FALSE(box_in_view(sub, v)) << i;
  }
  EXPECT_GT(out, 50000u);
  EXPECT_FALSE(group_in_view({INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY}, v));
  EXPECT_FALSE(group_in_view({0, 0, 1, -1, 1, 2}, v));  // empty in x
  EXPECT_TRUE(group_in_view({100, 100, 100, 101, INFINITY, 101}, v));
  EXPECT_FALSE(box_in_view({100, 100, 100, 101, 101, 101}, v));
  // Widened: a box 1e-5 beyond the left side plane (x >= -cx z / fx) is
  // out of view, and in view as a group's box.
  const ViewTransform a = view_transform(PointCloud{}, axis_camera(80, 60, 50));
  const float edge = -40.0f * 3.0f / 50.0f - 1e-5f;
  const std::array<float, 6> beyond{edge - 0.5f, -0.1f, 2.0f, edge, 0.1f, 3.0f};
  EXPECT_FALSE(box_in_view(beyond, a));
  EXPECT_TRUE(group_in_view(beyond, a));
}

// The chunks' first pass 16 points at a time (AVX-512) against 8 or 1 at a
// time: the same keys and counts, with culled, non-finite, behind-the-eye
// and border points, chunks that do not divide by 16 (60001 points, batches
// of 250), with and without batches, on one and two threads.
TEST(Project, WidePathGivesTheSameKeys) {
  if (!wide_simd_supported()) GTEST_SKIP() << "this CPU or build has no AVX-512 path";
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> u(-1.3f, 1.3f), z(-0.5f, 4);
  PointCloud c;
  for (int i = 0; i < 60001; ++i) c.positions.push_back({u(rng), u(rng), z(rng)});
  sort_morton(c);
  c.positions[5] = {NAN, 0.1f, 3.0f};
  c.positions[40000] = {0.2f, -INFINITY, 3.0f};
  const PointBatches batches = make_batches(c, 250);
  const Camera cam = axis_camera(97, 70, 60);
  for (int threads : {1, 2})
    for (const PointBatches* b : {static_cast<const PointBatches*>(nullptr), &batches}) {
      SCOPED_TRACE(std::to_string(threads) + " threads" + (b ? ", batches" : ""));
      set_thread_count(threads);
      PointImage narrow, wide;
      ProjectStats ns, ws;
      {
        const WideSimd mode(false);
        project(c, cam, narrow, &ns, b);
      }
      {
        const WideSimd mode(true);
        project(c, cam, wide, &ws, b);
      }
      EXPECT_EQ(keys_of(wide), keys_of(narrow));
      EXPECT_EQ(wide.depth.data, narrow.depth.data);
      EXPECT_EQ(wide.index.data, narrow.index.data);
      EXPECT_EQ(ws.projected, ns.projected);
      EXPECT_EQ(ws.culled, ns.culled);
      EXPECT_EQ(ws.pixels, ns.pixels);
      EXPECT_GT(ns.culled, 10000u);
      EXPECT_GT(ns.pixels, 4000u);
    }
  set_thread_count(0);
}

// The scatter's two orders (PointImage::ScatterOrder) give the same keys:
// a cloud of many points a pixel (31 where it lands) and one of about a
// point a pixel (where a minimum skipped shows: each front point wins),
// on 1 and 2 threads, 8 or 16 lanes, with batches and without (chunks of
// every length, so quarters of every size). Auto goes round the quarters
// after a frame of kDenseScatter or more points a pixel, and only then.
TEST(Project, ScatterOrdersGiveTheSameKeys) {
  using Order = PointImage::ScatterOrder;
  const Camera cam = axis_camera(61, 47, 40);
  PointCloud dense = random_cube(60000, -0.9f, 0.9f, 21, true);
  for (Vec3f& p : dense.positions) p.z += 2.5f;
  PointCloud sparse;
  add_plane(sparse, cam, 3.0, 1);
  add_plane(sparse, cam, 5.0, 2);  // behind: loses every pixel it lands on
  sort_morton(sparse);
  for (const PointCloud* c : {&dense, &sparse}) {
    const PointBatches batches = make_batches(*c, 700);
    const bool is_dense = c == &dense;
    for (int threads : {1, 2})
      for (bool wide : {false, true}) {
        if (wide && !wide_simd_supported()) continue;
        for (const PointBatches* b : {static_cast<const PointBatches*>(nullptr), &batches}) {
          SCOPED_TRACE(std::string(is_dense ? "dense" : "sparse") + ", " + std::to_string(threads) + " threads, " +
                       (wide ? "16 lanes" : "8 lanes or per point") + (b ? ", batches" : ""));
          set_thread_count(threads);
          const WideSimd lanes(wide);
          PointImage in_order, quarters, automatic;
          in_order.scatter_order = Order::InOrder;
          quarters.scatter_order = Order::Quarters;
          ProjectStats si, sq;
          project(*c, cam, in_order, &si, b);
          project(*c, cam, quarters, &sq, b);
          EXPECT_FALSE(si.scattered_by_quarters);
          EXPECT_TRUE(sq.scattered_by_quarters);
          EXPECT_EQ(keys_of(quarters), keys_of(in_order));
          EXPECT_EQ(sq.pixels, si.pixels);
          EXPECT_EQ(sq.projected, si.projected);
          EXPECT_DOUBLE_EQ(in_order.points_per_pixel, double(si.projected) / double(si.pixels));
          if (is_dense) {
            EXPECT_GT(in_order.points_per_pixel, 2 * kDenseScatter);
          } else {
            EXPECT_EQ(si.pixels, size_t(cam.width) * size_t(cam.height));
            EXPECT_LT(in_order.points_per_pixel, 2.0);
          }
          for (int frame = 0; frame < 2; ++frame) {
            ProjectStats sa;
            project(*c, cam, automatic, &sa, b);
            // The first frame knows no density yet: in order.
            EXPECT_EQ(sa.scattered_by_quarters, frame == 1 && is_dense) << "frame " << frame;
            EXPECT_EQ(keys_of(automatic), keys_of(in_order));
          }
        }
      }
  }
  set_thread_count(0);
}

// With Payload::Color the keys carry each point's color (its low 24 bits):
// a pixel holds its nearest point's color and, among points at exactly the
// same depth, the lowest color word, where Payload::Index holds the lowest
// index; the depths are the same. Every path: per point and 16 lanes, with
// and without batches (finer runs, units tested or not), 1 and 2 threads.
TEST(Project, PayloadCarriesTheNearestColorOrIntensity) {
  const Camera cam = axis_camera(64, 48, 50);
  PointCloud c;
  std::vector<int> pixel;  // each point's pixel, as add_plane lays them out
  auto plane = [&](double depth, int x0, int y0, int x1, int y1) {
    add_plane(c, cam, depth, 1, x0, y0, x1, y1);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) pixel.push_back(y * 64 + x);
  };
  for (int layer = 0; layer < 4; ++layer) plane(3.0, 0, 0, 64, 48);  // ties at every pixel
  plane(2.0, 10, 8, 30, 20);                                        // nearer, over part
  plane(5.0, 0, 0, 64, 48);                                         // farther
  std::mt19937 rng(21);
  for (uint32_t& col : c.colors) col = uint32_t(rng());  // the top byte too: the keys leave it out
  const std::vector<uint32_t> order = sort_morton(c);
  std::vector<int> pix(order.size());
  for (size_t i = 0; i < order.size(); ++i) pix[i] = pixel[order[i]];
  // The rules written out.
  std::vector<float> zmin(64 * 48, INFINITY);
  for (size_t i = 0; i < c.size(); ++i) zmin[size_t(pix[i])] = std::min(zmin[size_t(pix[i])], c.positions[i].z);
  ImageData<uint32_t> lowest_index(64 * 48, kNoPoint), lowest_color(64 * 48, kNoPoint);
  for (size_t i = 0; i < c.size(); ++i) {
    const size_t k = size_t(pix[i]);
    if (c.positions[i].z != zmin[k]) continue;
    lowest_index[k] = std::min(lowest_index[k], uint32_t(i));
    lowest_color[k] = std::min(lowest_color[k], c.colors[i] & kColorBits);
  }
  size_t differ = 0;  // pixels where the two rules pick different points
  for (size_t k = 0; k < lowest_index.size(); ++k) differ += (c.colors[lowest_index[k]] & kColorBits) != lowest_color[k];
  EXPECT_GT(differ, size_t(64 * 48 / 2));
  const PointBatches batches = make_batches(c, 256);
  for (int threads : {1, 2})
    for (bool wide : {false, true})
      for (const PointBatches* b : {static_cast<const PointBatches*>(nullptr), &batches}) {
        if (wide && !wide_simd_supported()) continue;
        SCOPED_TRACE(std::to_string(threads) + " threads" + (wide ? ", 16 lanes" : "") + (b ? ", batches" : ""));
        set_thread_count(threads);
        const WideSimd mode(wide);
        PointImage ic, ii;
        project(c, cam, ic, nullptr, b, Payload::Color);
        project(c, cam, ii, nullptr, b, Payload::Index);
        EXPECT_EQ(ic.payload, Payload::Color);
        EXPECT_EQ(ii.payload, Payload::Index);
        EXPECT_EQ(ic.index.data, lowest_color);
        EXPECT_EQ(ii.index.data, lowest_index);
        EXPECT_EQ(ic.depth.data, ii.depth.data);
        for (size_t k = 0; k < zmin.size(); ++k) ASSERT_EQ(ic.depth.data[k], zmin[k]) << k;
      }
  // The intensities' bits the same way, any NaN as kNaNBits: the nearer
  // square's point on pixel (10, 8), alone at its depth, has the NaN whose
  // bits are kNoPoint's, and two more NaNs of other bits are among the rest.
  std::uniform_real_distribution<float> level(-2, 50);
  for (size_t i = 0; i < c.size(); ++i) c.intensity.push_back(level(rng));
  for (size_t i = 0; i < c.size(); ++i)
    if (pix[i] == 8 * 64 + 10 && c.positions[i].z == 2.0f) c.intensity[i] = std::bit_cast<float>(kNoPoint);
  c.intensity[7] = std::bit_cast<float>(0xffc01234u);
  c.intensity[100] = std::bit_cast<float>(0x7f800001u);
  ImageData<uint32_t> lowest_bits(64 * 48, kNoPoint);
  for (size_t i = 0; i < c.size(); ++i) {
    const size_t k = size_t(pix[i]);
    if (c.positions[i].z == zmin[k]) lowest_bits[k] = std::min(lowest_bits[k], intensity_bits(c.intensity[i]));
  }
  ASSERT_EQ(lowest_bits[8 * 64 + 10], kNaNBits);
  for (int threads : {1, 2})
    for (bool wide : {false, true}) {
      if (wide && !wide_simd_supported()) continue;
      SCOPED_TRACE(std::to_string(threads) + " threads" + (wide ? ", 16 lanes" : "") + ", intensities");
      set_thread_count(threads);
      const WideSimd mode(wide);
      PointImage ib;
      project(c, cam, ib, nullptr, &batches, Payload::Intensity);
      EXPECT_EQ(ib.payload, Payload::Intensity);
      EXPECT_EQ(ib.index.data, lowest_bits);
    }
  set_thread_count(0);
  // A cloud without colors or intensities has none to carry.
  PointCloud gray;
  gray.positions = {{0, 0, 2}};
  PointImage img;
  for (Payload p : {Payload::Color, Payload::Intensity}) {
    try {
      project(gray, cam, img, nullptr, nullptr, p);
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Usage);
      EXPECT_NE(std::string(e.what()).find(p == Payload::Color ? "colors" : "intensities"), std::string::npos)
          << e.what();
    }
  }
}

// One PointImage through frames of changing size, view and thread count
// (its per-thread buffers are cleared by the merge and reused): every frame
// equals a fresh projection.
TEST(Project, ReusedBuffersGiveFreshResults) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1), z(1, 3);
  PointCloud c;
  for (int i = 0; i < 50000; ++i) c.positions.push_back({u(rng), u(rng), z(rng)});
  c.positions.push_back({0, 0, -1});  // culled: lands in the extra slot
  const PointBatches batches = make_batches(c, 512);
  PointImage reused;
  // (48 x 64: another shape with as many key slots, which keep their clear.)
  const int sizes[][3] = {{64, 48, 2}, {64, 48, 2}, {31, 17, 2}, {64, 48, 1}, {64, 48, 2}, {48, 64, 2}, {80, 80, 2}};
  for (int f = 0; f < 7; ++f) {
    set_thread_count(sizes[f][2]);
    Camera cam = axis_camera(sizes[f][0], sizes[f][1], 30 + 5 * f);
    PointImage fresh;
    project(c, cam, reused, nullptr, &batches);
    project(c, cam, fresh, nullptr, &batches);
    ASSERT_EQ(keys_of(reused), keys_of(fresh)) << "frame " << f;
    ASSERT_EQ(reused.index.data, fresh.index.data) << "frame " << f;
    // The keys left clear for the next frame (which clears none).
    ASSERT_TRUE(reused.keys_clear);
    ASSERT_TRUE(std::all_of(reused.key.data.begin(), reused.key.data.end(), [](uint64_t k) { return k == UINT64_MAX; }))
        << "frame " << f;
  }
  set_thread_count(0);
}

// Keys written between frames (keys_clear false, as stages.hpp asks) are
// cleared by the next frame; with keys_clear left true they would win their
// pixels (the nearest key: depth 0).
TEST(Project, ClearsKeysWrittenBetweenFrames) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-1, 1), z(1, 3);
  PointCloud c;
  for (int i = 0; i < 20000; ++i) c.positions.push_back({u(rng), u(rng), z(rng)});
  const Camera cam = axis_camera(64, 48, 30);
  PointImage p, fresh;
  project(c, cam, fresh);
  project(c, cam, p);
  std::fill(p.key.data.begin(), p.key.data.end(), 7);
  p.keys_clear = false;
  project(c, cam, p);
  EXPECT_EQ(keys_of(p), keys_of(fresh));
  p.key.data[5] = 7;  // not said: the next frame takes it for a point
  project(c, cam, p);
  EXPECT_EQ(p.index.data[5], 7u);
  EXPECT_EQ(p.depth.data[5], 0.0f);
}

// ---- pyramid

TEST(Pyramid, KeepsTheNearestChild) {
  PointCloud c;
  Camera cam = axis_camera(4, 4, 4);
  add_plane(c, cam, 2.0, 1);
  c.positions[5].z = 1.0f;  // pixel (1, 1) is nearer
  c.positions[5].x *= 0.5f;
  c.positions[5].y *= 0.5f;
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 3, pyr);
  ASSERT_EQ(pyr.levels(), 3);
  EXPECT_EQ(pyr.z[1].width, 2);
  EXPECT_FLOAT_EQ(pyr.z[1].at(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(pyr.z[1].at(1, 0), 2.0f);
  EXPECT_FLOAT_EQ(pyr.z[2].at(0, 0), 1.0f);
  // The texel keeps pixel (1, 1)'s point; its position is rebuilt from that
  // pixel's centre at depth 1 (where add_plane put it).
  EXPECT_EQ(pyr.src[2].at(0, 0), (1u << 16) | 1u);
  EXPECT_FLOAT_EQ(pyr.position(2, 0, 0).x, c.positions[5].x);
  EXPECT_FLOAT_EQ(pyr.position(2, 0, 0).z, 1.0f);
}

// A pixel holds a point where its depth is above 0 (PointImage::depth),
// which the pyramid's level 0 reads alone: the projection never writes a
// depth of 0 or less for a point, even where the camera's near plane lies
// behind it (taken as 0); the renderer refuses such a camera.
TEST(Pyramid, APointsDepthIsAboveZero) {
  PointCloud c;
  Camera cam = axis_camera(4, 4, 4);
  add_plane(c, cam, 2.0, 1);
  c.positions[5] = {0.125f, 0.125f, -1};  // behind the eye: would land on pixel (1, 1)
  c.positions[6] = {0, 0, 0};              // at the eye
  c.positions[7] = {0, 0, 1e-30f};         // just in front: lands on the centre pixel (2, 2)
  cam.near = -2;
  PointImage img;
  project(c, cam, img);
  int points = 0;
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) {
      const bool has = img.index.at(x, y) != kNoPoint;
      EXPECT_EQ(img.depth.at(x, y) > 0, has) << x << ", " << y;
      points += has;
    }
  EXPECT_EQ(points, 16 - 3);  // pixels (1, 1), (2, 1) and (3, 1) lost their points
  EXPECT_EQ(img.depth.at(2, 2), 1e-30f);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 2, pyr);
  EXPECT_TRUE(std::isinf(pyr.z[0].at(1, 1)));  // point 5's pixel: none now
  EXPECT_EQ(pyr.z[0].at(2, 2), 1e-30f);
  EXPECT_EQ(pyr.z[1].at(1, 1), 1e-30f);
  Renderer r(c);
  for (double near : {-2.0, double(NAN)}) {
    cam.near = near;
    try {
      r.render(cam, RenderOptions());
      ADD_FAILURE() << "no error for near " << near;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Usage);
      EXPECT_NE(std::string(e.what()).find("near plane"), std::string::npos) << e.what();
    }
  }
  cam.near = 0;
  const Frame& f = r.render(cam, RenderOptions());
  EXPECT_EQ(std::count_if(f.point_depth.data.begin(), f.point_depth.data.end(), [](float z) { return z > 0; }), 13);
  EXPECT_EQ(f.point_depth.at(2, 2), 1e-30f);
}

TEST(Pyramid, OddSizesAndEmptyBlocks) {
  PointCloud c;
  Camera cam = axis_camera(5, 3, 4);
  add_plane(c, cam, 2.0, 1, 4, 2, 5, 3);  // only pixel (4, 2)
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 3, pyr);
  EXPECT_EQ(pyr.z[1].width, 3);
  EXPECT_EQ(pyr.z[1].height, 2);
  EXPECT_FLOAT_EQ(pyr.z[1].at(2, 1), 2.0f);
  EXPECT_TRUE(std::isinf(pyr.z[1].at(0, 0)));
}

// Rows that no unit of the projection reaches (row_units 0) hold no point:
// the texels over them only are written without reading the rows below,
// and every level's depths, sources and positions are those of the full
// loops (the image's row_units cleared), bit for bit: an object moving over
// the rows of images of odd and even sizes, with 1 and 6 levels.
TEST(Pyramid, RowsNoUnitReachesGiveTheSameTexels) {
  PointCloud c = random_cube(20000, -0.3f, 0.3f, 4, false);
  for (Vec3f& p : c.positions) p.z += 4;
  const PointBatches batches = make_batches(c, 256);
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{150, 120}, {141, 77}})
    for (double dy : {-1.2, 0.0, 1.1}) {
      SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + ", object at " + std::to_string(dy));
      Camera cam = axis_camera(w, h, h);
      cam.cy += dy * h / 4;
      PointImage img;
      project(c, cam, img, nullptr, &batches);
      size_t unreached = 0;
      for (int y = 0; y < h; ++y) unreached += img.row_units[size_t(y)] == 0;
      EXPECT_GT(unreached, size_t(h / 4));
      PointImage full = img;
      full.row_units.clear();
      for (int levels : {6, 1}) {
        DepthPyramid a, b;
        build_depth_pyramid(img, cam, levels, a);
        build_depth_pyramid(full, cam, levels, b);
        ASSERT_EQ(a.levels(), levels);
        for (int k = 0; k < levels; ++k) {
          EXPECT_TRUE(same_bits(a.z[size_t(k)].data, b.z[size_t(k)].data)) << "level " << k;
          EXPECT_EQ(a.src[size_t(k)].data, b.src[size_t(k)].data) << "level " << k;
          EXPECT_TRUE(same_bits(a.point_x[size_t(k)].data, b.point_x[size_t(k)].data)) << "level " << k;
          EXPECT_TRUE(same_bits(a.point_y[size_t(k)].data, b.point_y[size_t(k)].data)) << "level " << k;
        }
      }
    }
}

// Levels 1 and up hold the positions of their texels' points, bit for bit
// (empty blocks included), in the vector loops and at the odd right and
// bottom edges; derive_positions() (what GlRenderer::read_pyramid uses)
// gives the same.
TEST(Pyramid, HoldsThePositionsOfItsPoints) {
  const PointCloud c = random_cube(20000, -1, 1, 5, false);
  const Camera cam = look_at({0.1, -2.6, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, 141, 77);
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 6, pyr);
  ASSERT_EQ(pyr.point_x.size(), 6u);
  ASSERT_EQ(pyr.point_y.size(), 6u);
  EXPECT_TRUE(pyr.point_x[0].data.empty() && pyr.point_y[0].data.empty());
  size_t empty = 0;
  for (int k = 1; k < pyr.levels(); ++k) {
    ASSERT_EQ(pyr.point_x[size_t(k)].width, pyr.z[size_t(k)].width);
    ASSERT_EQ(pyr.point_y[size_t(k)].height, pyr.z[size_t(k)].height);
    for (int y = 0; y < pyr.z[size_t(k)].height; ++y)
      for (int x = 0; x < pyr.z[size_t(k)].width; ++x) {
        const Vec3f p = pyr.position(k, x, y);
        ASSERT_TRUE(same_bits(pyr.point_x[size_t(k)].at(x, y), p.x)) << "level " << k << " at " << x << ", " << y;
        ASSERT_TRUE(same_bits(pyr.point_y[size_t(k)].at(x, y), p.y)) << "level " << k << " at " << x << ", " << y;
        empty += !(pyr.z[size_t(k)].at(x, y) < INFINITY);
      }
  }
  EXPECT_GT(empty, 0u);
  DepthPyramid derived = pyr;
  for (auto& i : derived.point_x) std::fill(i.data.begin(), i.data.end(), 0.0f);
  derived.point_y.clear();
  derived.derive_positions();
  for (int k = 1; k < pyr.levels(); ++k) {
    EXPECT_TRUE(same_bits(derived.point_x[size_t(k)].data, pyr.point_x[size_t(k)].data)) << "level " << k;
    EXPECT_TRUE(same_bits(derived.point_y[size_t(k)].data, pyr.point_y[size_t(k)].data)) << "level " << k;
  }
}

// ---- level map

TEST(LevelMap, LevelFromSide) {
  EXPECT_EQ(level_from_side(3, 7), 0);
  EXPECT_EQ(level_from_side(1, 7), 0);
  EXPECT_EQ(level_from_side(6, 7), 1);
  EXPECT_EQ(level_from_side(24, 7), 3);
  EXPECT_EQ(level_from_side(24 * 1.4, 7), 3);   // log2 = 3.49 rounds down
  EXPECT_EQ(level_from_side(24 * 1.42, 7), 4);  // log2 = 3.51 rounds up
  EXPECT_EQ(level_from_side(1e9, 7), 7);
  EXPECT_EQ(level_from_side(INFINITY, 5), 5);
  EXPECT_EQ(level_from_side(NAN, 5), 0);
}

// The bounds the GL backend compares with give level_from_side exactly,
// for the depth rule (p / z) and the density rule (p / sqrt(sigma)), at
// random values and on both sides of every bound.
TEST(LevelMap, LevelBoundsAgreeWithLevelFromSide) {
  std::mt19937 rng(7);
  for (double p : {0.7, 5.0, 26.5, 150.0, 1e4}) {
    for (int max_level : {0, 3, 7, 12}) {
      const auto zb = depth_level_bounds(p, max_level);
      const auto sb = density_level_bounds(p, max_level);
      auto level_z = [&](float z) {
        int l = 0;
        for (int j = 0; j < std::min(max_level, kMaxLevels); ++j) l += z <= zb[size_t(j)];
        return l;
      };
      auto level_s = [&](float s) {
        int l = 0;
        for (int j = 0; j < std::min(max_level, kMaxLevels); ++j) l += s <= sb[size_t(j)];
        return l;
      };
      std::vector<float> zs;
      std::uniform_real_distribution<float> e(-12.0f, 12.0f);
      for (int i = 0; i < 2000; ++i) zs.push_back(std::exp2(e(rng)));
      for (int j = 0; j < std::min(max_level, kMaxLevels); ++j)
        for (float b : {zb[size_t(j)], sb[size_t(j)]})
          if (b > 0 && std::isfinite(b))
            zs.insert(zs.end(), {b, std::nextafter(b, 0.0f), std::nextafter(b, INFINITY)});
      for (float z : zs) {
        ASSERT_EQ(level_z(z), level_from_side(p / double(z), max_level)) << "p " << p << " z " << z;
        ASSERT_EQ(level_s(z), level_from_side(p / std::sqrt(double(z)), max_level))
            << "p " << p << " sigma " << z;
      }
    }
  }
}

TEST(LevelMap, FixedSetsOnlyPointPixels) {
  PointCloud c;
  Camera cam = axis_camera(8, 8, 8);
  add_plane(c, cam, 2.0, 2);
  PointImage img;
  project(c, cam, img);
  LevelMap lm;
  level_map_fixed(img, 4, lm);
  EXPECT_EQ(lm.cell, 16);  // per cell: one cell covers the 8x8 image
  EXPECT_EQ(lm.cells.size(), 1u);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 2, pyr);
  const Image<uint8_t> px = per_pixel_levels(lm, pyr);
  EXPECT_EQ(px.at(0, 0), 4);
  EXPECT_EQ(px.at(1, 1), 0);
  EXPECT_EQ(std::count(px.data.begin(), px.data.end(), uint8_t(4)), 16);
}

TEST(LevelMap, DepthRuleIsPOverZ) {
  // z = 2, p = 48: L = 24 pixels = 3 * 2^3, level 3. z = 4: L = 12, level 2.
  PointCloud c;
  Camera cam = axis_camera(32, 16, 32);
  add_plane(c, cam, 2.0, 1, 0, 0, 16, 16);
  add_plane(c, cam, 4.0, 1, 16, 0, 32, 16);
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 4, pyr);
  LevelMap lm;
  level_map_depth(img, pyr, 48, 7, lm);
  // Per cell: a cell a texel of level 3 (8 pixels a side).
  EXPECT_EQ(lm.cell, 8);
  EXPECT_EQ(lm.cells.width, 4);
  EXPECT_EQ(lm.cells.height, 2);
  const Image<uint8_t> px = per_pixel_levels(lm, pyr);
  EXPECT_EQ(px.at(3, 3), 3);
  EXPECT_EQ(px.at(20, 3), 2);
  // With a pyramid lower than level 3, its top level's texels (2 pixels).
  DepthPyramid low;
  build_depth_pyramid(img, cam, 2, low);
  level_map_depth(img, low, 48, 7, lm);
  EXPECT_EQ(lm.cell, 2);
  EXPECT_EQ(per_pixel_levels(lm, low).data, px.data);
  // A pyramid of another image is refused.
  DepthPyramid other;
  EXPECT_THROW(level_map_depth(img, other, 48, 7, lm), Error);
  build_depth_pyramid(img, cam, 4, other);
  other.z[3].reshape(3, 2);
  EXPECT_THROW(level_map_depth(img, other, 48, 7, lm), Error);
}

namespace {

// One 16x16 cell seen by a 16x16 camera of focal 16: 32 points at z = 1 and
// 32 at z = 1.03 in the top half (every 2nd pixel), 128 points at z = 1.5 in
// the bottom half.
PointImage three_layer_cell() {
  PointCloud c;
  const Camera cam = axis_camera(16, 16, 16);
  add_plane(c, cam, 1.0, 2, 0, 0, 16, 8);
  add_plane(c, cam, 1.03, 2, 1, 1, 16, 8);
  add_plane(c, cam, 1.5, 1, 0, 8, 16, 16);
  PointImage img;
  project(c, cam, img);
  return img;
}

}  // namespace

namespace {

// level_map_density on the pyramid of `img` (the camera's intrinsics do not
// matter to it): its level 0 alone, or `levels` levels, with which a cell of
// 2^j pixels takes its nearest depths from level j.
void density_levels(const PointImage& img, const DensityOptions& o, DensityGrid& g, LevelMap& lm, int levels = 1) {
  DepthPyramid pyr;
  build_depth_pyramid(img, axis_camera(img.depth.width, img.depth.height, 1), levels, pyr);
  level_map_density(pyr, o, g, lm);
}

}  // namespace

TEST(LevelMap, DensityGridCountsOnlyFrontPoints) {
  // With e = 0.04 both top layers are front points (64), the back plane not.
  const PointImage img = three_layer_cell();
  DensityOptions o;
  DensityGrid g;
  LevelMap lm;
  density_levels(img, o, g, lm);
  ASSERT_EQ(g.front_count.width, 1);
  EXPECT_FLOAT_EQ(g.zmin.at(0, 0), 1.0f);
  EXPECT_EQ(g.front_count.at(0, 0), 64u);
  EXPECT_FLOAT_EQ(g.sigma.at(0, 0), 64.0f / 256.0f);
  // L = 5 / sqrt(0.25) = 10 px: log2(10 / 3) = 1.74, level 2.
  EXPECT_EQ(g.raw_level.at(0, 0), 2);
  EXPECT_EQ(lm.level.at(0, 0), 2);
}

TEST(LevelMap, DensityThresholdRelativeToTheCell) {
  // The same cell as above, with e given in cell widths at zmin: one cell
  // width at z = 1 with focal 16 is 16 / 16 = 1 scene unit, so e_cells = 0.02
  // is e = 0.02 (only the z = 1 points) and e_cells = 0.05 is e = 0.05 (both
  // front layers).
  const PointImage img = three_layer_cell();
  DensityOptions o;
  o.focal = 16;
  DensityGrid g;
  LevelMap lm;
  o.e_cells = 0.02;
  density_levels(img, o, g, lm);
  EXPECT_EQ(g.front_count.at(0, 0), 32u);
  o.e_cells = 0.05;
  density_levels(img, o, g, lm);
  EXPECT_EQ(g.front_count.at(0, 0), 64u);
  o.e_cells = 0.6;  // e = 0.6 reaches the back plane too
  density_levels(img, o, g, lm);
  EXPECT_EQ(g.front_count.at(0, 0), 64u + 128u);
}

TEST(LevelMap, DensityEmptyCellsHaveNoLevel) {
  PointCloud c;
  Camera cam = axis_camera(48, 16, 16);
  add_plane(c, cam, 1.0, 1, 0, 0, 16, 16);  // cell 0 full, cells 1 and 2 empty
  add_plane(c, cam, 1.0, 4, 32, 0, 48, 16);  // cell 2: 16 points
  PointImage img;
  project(c, cam, img);
  DensityGrid g;
  LevelMap lm;
  density_levels(img, DensityOptions{}, g, lm);
  EXPECT_EQ(g.raw_level.at(1, 0), -1);
  EXPECT_EQ(g.cell_level.at(1, 0), -1);
  // cell 0: sigma = 1, L = 5, level round(log2(5/3)) = 1; cell 2: sigma =
  // 1/16, L = 20, level round(2.74) = 3. The median of {1, 3} is 1 for both.
  EXPECT_EQ(g.raw_level.at(0, 0), 1);
  EXPECT_EQ(g.raw_level.at(2, 0), 3);
  EXPECT_EQ(g.cell_level.at(0, 0), 1);
  EXPECT_EQ(g.cell_level.at(2, 0), 3);  // its only neighbours: itself (cell 1 empty)
}

namespace {

// The density grid written out plainly, cell by cell and pixel by pixel:
// level_map_density (8 or 16 columns at a time, or row by row in a portable
// build) gives the same grid and levels, for cells narrower, as wide as and
// wider than 8 and 16 pixels, images that do not divide into cells, both
// front thresholds, with the cells' nearest depths from the pixels or (cells
// of 8 and 16 with a pyramid of 6 levels) from the pyramid.
void expect_plain_grid() {
  const PointCloud c = random_cube(60000, -1, 1, 3, true);
  const Camera cam = look_at({0.2, -2.4, 0.3}, {0, 0, 0}, {0, 0, 1}, 60, 203, 150);
  PointImage img;
  project(c, cam, img);
  for (int cell : {5, 8, 16, 37})
    for (double e_cells : {0.0, 0.5})
    for (int pyramid_levels : {1, 6}) {
      SCOPED_TRACE("cell " + std::to_string(cell) + ", e_cells " + std::to_string(e_cells) + ", pyramid levels " +
                   std::to_string(pyramid_levels));
      DensityOptions o;
      o.cell = cell;
      o.e = 0.05;
      o.e_cells = e_cells;
      o.focal = cam.fx;
      DensityGrid g;
      LevelMap lm;
      density_levels(img, o, g, lm, pyramid_levels);
      const int gw = (cam.width + cell - 1) / cell, gh = (cam.height + cell - 1) / cell;
      ASSERT_EQ(g.zmin.width, gw);
      ASSERT_EQ(g.zmin.height, gh);
      std::set<uint32_t> counts;
      std::set<int8_t> levels;
      for (int cy = 0; cy < gh; ++cy)
        for (int cx = 0; cx < gw; ++cx) {
          const int x0 = cx * cell, x1 = std::min(cam.width, x0 + cell);
          const int y0 = cy * cell, y1 = std::min(cam.height, y0 + cell);
          float zmin = INFINITY;
          for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x)
              if (img.index.at(x, y) != kNoPoint) zmin = std::min(zmin, img.depth.at(x, y));
          int8_t level = -1;
          if (zmin < INFINITY) {
            const float e = e_cells > 0 ? float(e_cells * cell / cam.fx) * zmin : float(o.e);
            uint32_t count = 0;
            for (int y = y0; y < y1; ++y)
              for (int x = x0; x < x1; ++x)
                count += img.index.at(x, y) != kNoPoint && img.depth.at(x, y) - zmin < e;
            const float sigma = float(count) / float((x1 - x0) * (y1 - y0));
            level = int8_t(level_from_side(o.p / std::sqrt(double(sigma)), o.max_level));
            ASSERT_EQ(g.zmin.at(cx, cy), zmin) << "cell " << cx << ", " << cy;
            ASSERT_EQ(g.front_count.at(cx, cy), count) << "cell " << cx << ", " << cy;
            ASSERT_EQ(g.sigma.at(cx, cy), sigma) << "cell " << cx << ", " << cy;
            counts.insert(count);
          }
          ASSERT_EQ(g.raw_level.at(cx, cy), level) << "cell " << cx << ", " << cy;
          levels.insert(level);
        }
      for (int y = 0; y < cam.height; ++y)
        for (int x = 0; x < cam.width; ++x)
          ASSERT_EQ(lm.level.at(x, y), img.index.at(x, y) == kNoPoint
                                           ? 0
                                           : std::max<int8_t>(0, g.cell_level.at(x / cell, y / cell)))
              << "pixel " << x << ", " << y;
      // Cells of several counts and levels, and empty ones.
      EXPECT_GE(counts.size(), 4u);
      EXPECT_GE(levels.size(), 3u);
      EXPECT_TRUE(levels.count(-1)) << "no empty cell";
    }
}

}  // namespace

TEST(LevelMap, DensityGridIsThePlainCount) {
  const WideSimd narrow(false);
  expect_plain_grid();
}

// The 16-column path (AVX-512), where the CPU has it.
TEST(LevelMap, DensityWidePathIsThePlainCount) {
  if (!wide_simd_supported()) GTEST_SKIP() << "this CPU or build has no AVX-512 path";
  const WideSimd wide(true);
  ASSERT_TRUE(wide_simd());
  expect_plain_grid();
}

TEST(LevelMap, MedianRemovesASpike) {
  Image<int8_t> in(5, 5, 2), out;
  in.at(2, 2) = 6;
  median_filter_levels(in, out);
  for (int8_t v : out.data) EXPECT_EQ(v, 2);
}

TEST(LevelMap, MedianKeepsAStepAndSkipsEmpty) {
  Image<int8_t> in(4, 3, 1), out;
  for (int y = 0; y < 3; ++y) in.at(2, y) = in.at(3, y) = 4;
  in.at(0, 0) = -1;
  median_filter_levels(in, out);
  EXPECT_EQ(out.at(0, 0), -1);
  EXPECT_EQ(out.at(0, 1), 1);
  EXPECT_EQ(out.at(1, 1), 1);  // 3 x 1, 3 x 4 (and 1 empty... no: 6 of 1, 3 of 4)
  EXPECT_EQ(out.at(3, 1), 4);
}

// Every cell against the rule written out (the lower middle of the sorted
// levels of the 3 x 3 cells that have one; -1 where the cell has none), on
// random grids with empty cells (one narrower than a run of 64 cells, one
// of three runs), one and two threads, `out` stale before.
TEST(LevelMap, MedianIsTheLowerMiddleOfTheCellsWithALevel) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> level(-1, 7);
  for (const auto& [w, h] : {std::pair{37, 23}, std::pair{150, 7}})
    for (int threads : {1, 2}) {
      Image<int8_t> in(w, h);
      for (int8_t& v : in.data) v = int8_t(level(rng));
      set_thread_count(threads);
      Image<int8_t> out(w, h, 99);
      median_filter_levels(in, out);
      for (int y = 0; y < in.height; ++y)
        for (int x = 0; x < in.width; ++x) {
          std::vector<int> v;
          for (int yy = std::max(0, y - 1); yy <= std::min(in.height - 1, y + 1); ++yy)
            for (int xx = std::max(0, x - 1); xx <= std::min(in.width - 1, x + 1); ++xx)
              if (in.at(xx, yy) >= 0) v.push_back(in.at(xx, yy));
          std::sort(v.begin(), v.end());
          const int want = in.at(x, y) < 0 ? -1 : v[(v.size() - 1) / 2];
          ASSERT_EQ(out.at(x, y), want) << w << "x" << h << " at " << x << "," << y << ", " << threads << " threads";
        }
    }
  set_thread_count(0);
}

// ---- occlusion

namespace {

struct Planes {
  PointCloud cloud;
  size_t front = 0;  // points [0, front) are the front plane
};

// A dense back plane at z = 4 seen through a sparse front plane at z = 2
// covering the middle of the image, with every `step`-th pixel holding a
// front point.
Planes plane_behind_plane(const Camera& cam, int step) {
  Planes p;
  add_plane(p.cloud, cam, 2.0, step, 16, 16, cam.width - 16, cam.height - 16);
  p.front = p.cloud.size();
  add_plane(p.cloud, cam, 4.0, 1);
  return p;
}

}  // namespace

class OcclusionByMethod : public ::testing::TestWithParam<Method> {};

TEST_P(OcclusionByMethod, BackPlaneThroughSparseFrontPlaneIsRemoved) {
  const Camera cam = axis_camera(128, 128, 128);
  for (int step : {2, 3, 4}) {
    Planes pl = plane_behind_plane(cam, step);
    Renderer r(pl.cloud);
    RenderOptions o;
    o.method = GetParam();
    o.winners = true;  // the winners read below
    // The depth rule's p depends on the setup: here L must reach ~2 steps.
    if (o.method == Method::Depth) o.param = 2.0 * 3 * step * 2;
    if (o.method == Method::Fixed) o.param = step <= 2 ? 1 : 2;
    const Frame& f = r.render(cam, o);
    // The front plane spans [16, 112); its interior [32, 96) keeps clear of
    // the corner cells, whose density level the 3x3 median lowers.
    size_t front_kept = 0, back_in_gaps = 0, back_removed = 0;
    const auto& idx = r.points().index;
    for (int y = 32; y < cam.height - 32; ++y)
      for (int x = 32; x < cam.width - 32; ++x) {
        const uint32_t i = idx.at(x, y);
        ASSERT_NE(i, kNoPoint);
        const uint8_t code = f.mask.at(x, y);
        if (i < pl.front) {
          front_kept += code == kMaskKept;
        } else {
          ++back_in_gaps;
          back_removed += code == kMaskRemoved;
        }
      }
    size_t front_inner = 0;
    for (int y = 32; y < cam.height - 32; ++y)
      for (int x = 32; x < cam.width - 32; ++x) front_inner += idx.at(x, y) < pl.front;
    EXPECT_GE(double(back_removed), 0.99 * double(back_in_gaps))
        << method_name(o.method) << " step " << step << ": removed " << back_removed << " of "
        << back_in_gaps << " back points in the gaps";
    EXPECT_GE(double(front_kept), 0.99 * double(front_inner))
        << method_name(o.method) << " step " << step << ": kept " << front_kept << " of "
        << front_inner << " front points";
  }
}

INSTANTIATE_TEST_SUITE_P(Rules, OcclusionByMethod,
                         ::testing::Values(Method::Fixed, Method::Depth, Method::Density),
                         [](const auto& info) { return std::string(method_name(info.param)); });

TEST(Occlusion, SinglePlaneKeepsItsPointsUnderDensityDefaults) {
  // Frontal and tilted planes at many densities: at least 99% kept.
  const Camera cam = axis_camera(160, 120, 140);
  for (int step : {1, 2, 3, 5, 8}) {
    for (double tilt : {0.0, 0.8, 1.6}) {
      PointCloud c;
      add_plane(c, cam, 3.0, step);
      for (Vec3f& p : c.positions) p.z = float(3.0 + tilt * p.x + 0.3 * tilt * p.y);
      Renderer r(c);
      RenderOptions o;  // density, defaults
      r.render(cam, o);
      const RenderStats& st = r.stats();
      EXPECT_GE(double(st.kept), 0.99 * double(st.project.pixels))
          << "step " << step << " tilt " << tilt << ": removed " << st.removed << " of "
          << st.project.pixels;
    }
  }
}

namespace {

// Projects `c` and runs the occlusion test at one fixed level.
OcclusionMask occlude_at_level(const PointCloud& c, const Camera& cam, int level) {
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, level + 1, pyr);
  LevelMap lm;
  level_map_fixed(img, level, lm);
  OcclusionMask m;
  estimate_occlusion(pyr, lm, 0.12, m);
  return m;
}

}  // namespace

TEST(Occlusion, KeepAllKeepsExactlyThePixelsWithAPoint) {
  const PointCloud c = random_cube(3000, -1, 1, 8, false);
  const Camera cam = look_at({0.2, -3.0, 0.3}, {0, 0, 0}, {0, 0, 1}, 60, 67, 45);
  PointImage img;
  project(c, cam, img);
  OcclusionMask m;
  m.code.resize(67, 45, kMaskRemoved);  // stale codes from an earlier frame
  keep_all(img, m);
  size_t points = 0;
  for (size_t i = 0; i < img.index.size(); ++i) {
    const bool has = img.index.data[i] != kNoPoint;
    points += has;
    ASSERT_EQ(m.code.data[i], has ? kMaskKept : kMaskEmpty) << "pixel " << i;
  }
  EXPECT_EQ(m.kept, points);
  EXPECT_EQ(m.removed, 0u);
  EXPECT_GT(points, 500u);
  EXPECT_LT(points, img.index.size() / 2);
}

TEST(Occlusion, BackgroundIsNotTested) {
  PointCloud c;
  const Camera cam = axis_camera(32, 32, 32);
  add_plane(c, cam, 2.0, 1, 8, 8, 24, 24);
  const OcclusionMask m = occlude_at_level(c, cam, 3);
  EXPECT_EQ(m.code.at(0, 0), kMaskEmpty);
  EXPECT_EQ(m.code.at(16, 16), kMaskKept);
  EXPECT_EQ(m.removed + m.kept, 16u * 16u);
}

TEST(Occlusion, IsolatedPointBehindACrossIsRemovedOnlyWhenSurrounded) {
  // A point at z = 4 with nearer points at z = 2 in all 8 neighbours: removed.
  // With 3 of 8 neighbours nearer: kept.
  const Camera cam = axis_camera(9, 9, 9);
  for (int nearer : {8, 3}) {
    PointCloud c;
    add_plane(c, cam, 4.0, 1, 4, 4, 5, 5);
    int n = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        if (!dx && !dy) continue;
        add_plane(c, cam, n++ < nearer ? 2.0 : 4.0, 1, 4 + dx, 4 + dy, 5 + dx, 5 + dy);
      }
    const OcclusionMask m = occlude_at_level(c, cam, 0);
    EXPECT_EQ(m.code.at(4, 4), nearer == 8 ? kMaskRemoved : kMaskKept) << nearer << " nearer";
  }
}

namespace {

// The rule of stages.hpp written out plainly (plain_occlusion_sum):
// estimate_occlusion (vectorized) gives the same mask, bit for bit,
// for a random scene at width x height with random levels 0..max_level per
// pixel and a pyramid of `pyramid_levels` levels. `scale`: the scene's
// scale (the cloud, the eye and the near plane); `one_by_one`: whether the
// row kernels must set their estimates aside for it (OcclusionMask::
// one_by_one; always false pixel by pixel).
void expect_plain_rule(int width, int height, int pyramid_levels, int max_level, uint32_t seed, double scale = 1,
                       [[maybe_unused]] bool one_by_one = false) {
  SCOPED_TRACE(std::to_string(width) + "x" + std::to_string(height) + ", " +
               std::to_string(pyramid_levels) + " pyramid levels, scale " + std::to_string(std::log2(scale)) + " (log2)");
  // About 3 points a pixel.
  PointCloud c = random_cube(size_t(width) * size_t(height) * 3, -1, 1, 21, true);
  for (Vec3f& p : c.positions) p = Vec3f{float(p.x * scale), float(p.y * scale), float(p.z * scale)};
  Camera cam = look_at({0.1 * scale, -2.6 * scale, 0.4 * scale}, {0, 0, 0}, {0, 0, 1}, 60, width, height);
  cam.near = look_at({0.1, -2.6, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, width, height).near * scale;
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, pyramid_levels, pyr);
  LevelMap lm;
  lm.level.resize(cam.width, cam.height, 0);
  std::mt19937 rng(seed);
  for (auto& l : lm.level.data) l = uint8_t(rng() % uint32_t(max_level + 1));
  OcclusionMask m;
  m.code.resize(cam.width, cam.height, kMaskRemoved);  // stale codes from an earlier frame
  estimate_occlusion(pyr, lm, 0.2, m);
#if defined(__AVX2__)
  EXPECT_EQ(m.one_by_one, one_by_one);
  // Set aside, every tested pixel is tested again; else a few.
  if (one_by_one)
    EXPECT_EQ(m.tested_again, m.kept + m.removed);
  else
    EXPECT_LT(m.tested_again, (m.kept + m.removed) / 50);
#else
  EXPECT_FALSE(m.one_by_one);
  EXPECT_EQ(m.tested_again, 0u);
#endif
  size_t removed = 0, background = 0, background_groups = 0;
  std::vector<PixelSum> sums;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      if (x % 16 == 0 && x + 16 <= cam.width &&
          std::all_of(&pyr.z[0].at(x, y), &pyr.z[0].at(x, y) + 16, [](float z) { return !(z < INFINITY); }))
        ++background_groups;  // a vector of background, which the kernels skip
      if (!(pyr.z[0].at(x, y) < INFINITY)) {
        ASSERT_EQ(m.code.at(x, y), kMaskEmpty) << "pixel " << x << ", " << y;
        ++background;
        continue;
      }
      const float sum = plain_occlusion_sum(pyr, lm, x, y);
      sums.push_back({x, y, sum});
      const uint8_t want = sum < float(0.2 * 8.0) ? kMaskRemoved : kMaskKept;
      removed += want == kMaskRemoved;
      ASSERT_EQ(m.code.at(x, y), want) << "pixel " << x << ", " << y;
    }
  EXPECT_EQ(m.removed, removed);
  EXPECT_GT(background, 0u);
  EXPECT_GT(background_groups, 0u);
  // Both outcomes common (about a third and a fifth of the pixels).
  EXPECT_GT(removed, size_t(width) * size_t(height) / 20);
  EXPECT_GT(m.kept, size_t(width) * size_t(height) / 10);
  // The same sums to the last bit, not only the same side of one
  // threshold: at a threshold of exactly a pixel's sum / 8 the pixel is
  // kept, one float above it removed (a sector's openness one ulp off, e.g.
  // an fma written as a product and a sum, moves the sums of many pixels).
  // Pixels all over the image, and pixels on its edges (whose cells
  // outside the image the tests go around one by one).
  auto mask_at = [&](double threshold) {
    estimate_occlusion(pyr, lm, threshold, m);
    return m.code;
  };
  expect_sums_exactly(sums, 48, mask_at);
  std::vector<PixelSum> edges;
  for (const PixelSum& p : sums)
    if (p.x == 0 || p.y == 0 || p.x == cam.width - 1 || p.y == cam.height - 1) edges.push_back(p);
  expect_sums_exactly(edges, 24, mask_at);
}

}  // namespace

// The narrow paths: 8 pixels at a time in an AVX2 build (pixel by pixel at
// the rows' ends and near the top and bottom), pixel by pixel in a portable
// one. Widths that are not a multiple of 8 or 16 and pyramids whose top
// levels are narrower than a group (their texels span whole groups) exercise
// the groups' edges, here and in the test below.
TEST(Occlusion, MatchesThePlainRuleExactly) {
  const WideSimd narrow(false);
  ASSERT_FALSE(wide_simd());
  expect_plain_rule(131, 97, 5, 6, 4);
  expect_plain_rule(250, 170, 8, 9, 5);
}

// The 16-pixel path (AVX-512), where the CPU has it.
TEST(Occlusion, WidePathMatchesThePlainRuleExactly) {
  if (!wide_simd_supported()) GTEST_SKIP() << "this CPU or build has no AVX-512 path";
  const WideSimd wide(true);
  ASSERT_TRUE(wide_simd());
  expect_plain_rule(131, 97, 5, 6, 4);
  expect_plain_rule(250, 170, 8, 9, 5);
}

// Scenes so small or so large that a neighbour's |d|^2 leaves the range
// where the row kernels' estimates are bounded (denormal, or past the
// largest float; occlusion_row.inl): the same verdicts, the kernels then
// testing every pixel one by one. At each lane width.
TEST(Occlusion, TinyAndHugeScenesMatchThePlainRuleExactly) {
  for (const bool w : {false, true}) {
    if (w && !wide_simd_supported()) continue;
    const WideSimd wide(w);
    SCOPED_TRACE(w ? "16 lanes" : "8 lanes or pixel by pixel");
    expect_plain_rule(131, 97, 5, 6, 4, 0x1p-62, true);
    expect_plain_rule(131, 97, 5, 6, 4, 0x1p-73, true);
    expect_plain_rule(131, 97, 5, 6, 4, 0x1p62, true);
    expect_plain_rule(131, 97, 5, 6, 4, 0x1p-30, false);  // still in range
    expect_plain_rule(131, 97, 5, 6, 4, 0x1p50, false);
  }
}

// The row kernels keep a table of the pyramid's levels, up to 32: a
// pyramid of 32 (the top 27 one texel each) gives the plain rule's verdicts
// at every level, at each lane width; one of 33, or of none, is an error
// (not a read past the table or an empty pyramid's level 0).
TEST(Occlusion, PyramidsOfUpTo32LevelsAreTested) {
  for (const bool w : {false, true}) {
    if (w && !wide_simd_supported()) continue;
    const WideSimd wide(w);
    SCOPED_TRACE(w ? "16 lanes" : "8 lanes or pixel by pixel");
    expect_plain_rule(131, 97, 32, 40, 7);
  }
  const PointCloud c = random_cube(3000, -1, 1, 5, true);
  const Camera cam = look_at({0, -3, 0}, {0, 0, 0}, {0, 0, 1}, 60, 40, 30);
  PointImage img;
  project(c, cam, img);
  LevelMap lm;
  lm.level.resize(cam.width, cam.height, 3);
  OcclusionMask m;
  DepthPyramid pyr;
  EXPECT_THROW(estimate_occlusion(pyr, lm, 0.2, m), Error);
  build_depth_pyramid(img, cam, 33, pyr);
  EXPECT_THROW(estimate_occlusion(pyr, lm, 0.2, m), Error);
  build_depth_pyramid(img, cam, 32, pyr);
  estimate_occlusion(pyr, lm, 0.2, m);
  EXPECT_GT(m.kept, 0u);
}

// The depths the row kernels report for the check above come from the
// tested lanes only: a row's last, partial group (a width not a multiple
// of 16 or 8) with points in it must not count its lanes past the edge
// (which load as 0) and set the estimates aside. The eye inside a cube of
// points: points in every column.
TEST(Occlusion, PartialGroupsKeepTheEstimates) {
  for (const bool w : {false, true}) {
    if (w && !wide_simd_supported()) continue;
    const WideSimd wide(w);
    const PointCloud c = random_cube(131 * 97 * 6, -1, 1, 5, true);
    const Camera cam = look_at({0, 0, 0}, {0.2, 0.1, 1}, {0, -1, 0}, 70, 131, 97);
    PointImage img;
    project(c, cam, img);
    DepthPyramid pyr;
    build_depth_pyramid(img, cam, 5, pyr);
    size_t points = 0, at_edge = 0;  // pixels with a point; those in the last 3 columns (128-130)
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x)
        if (pyr.z[0].at(x, y) < INFINITY) ++points, at_edge += x >= 128;
    ASSERT_GT(at_edge, 50u);
    LevelMap lm;
    lm.level.resize(cam.width, cam.height, 2);
    OcclusionMask m;
    estimate_occlusion(pyr, lm, 0.2, m);
    EXPECT_FALSE(m.one_by_one) << (w ? "16 lanes" : "8 lanes or pixel by pixel");
    EXPECT_EQ(m.kept + m.removed, points);
  }
}

// The density rule's level map in its per-cell form (the renderer's)
// against its per-pixel form: per_pixel_levels() gives the per-pixel map,
// and the occlusion test the same codes and counts from either, for cells
// of 16, 12, 8 and 5 pixels (the last three not dividing the width; 8 the
// depth rule's cells, expanded once a row of cells), on each lane width
// and 1 and 2 threads; and the depth rule's cells (texels of level 3)
// against their per-pixel form. A map of the wrong size is an error.
TEST(Occlusion, PerCellLevelsGiveThePerPixelLevelsMask) {
  const PointCloud c = random_cube(131 * 97 * 3, -1, 1, 21, true);
  const Camera cam = look_at({0.1, -2.6, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, 131, 97);
  PointImage img;
  project(c, cam, img);
  DepthPyramid pyr;
  build_depth_pyramid(img, cam, 6, pyr);
  for (int cell : {16, 12, 8, 5}) {
    DensityOptions o;
    o.cell = cell;
    o.p = 12;  // levels 0 to 4 here
    DensityGrid g;
    LevelMap per, cells;
    level_map_density(pyr, o, g, per);
    o.per_pixel = false;
    level_map_density(pyr, o, g, cells);
    EXPECT_EQ(per.cell, 0);
    EXPECT_EQ(cells.cell, cell);
    EXPECT_EQ(cells.level.size(), 0u);
    EXPECT_EQ(per_pixel_levels(cells, pyr).data, per.level.data) << "cells of " << cell;
    EXPECT_EQ(per_pixel_levels(per, pyr).data, per.level.data);
    std::set<uint8_t> distinct(per.level.data.begin(), per.level.data.end());
    EXPECT_GE(distinct.size(), 3u) << "cells of " << cell;
    for (bool wide : {false, true}) {
      if (wide && !wide_simd_supported()) continue;
      const WideSimd lanes(wide);
      for (int threads : {1, 2}) {
        set_thread_count(threads);
        OcclusionMask a, b;
        b.code.resize(cam.width, cam.height, kMaskRemoved);  // stale codes
        estimate_occlusion(pyr, per, 0.2, a);
        estimate_occlusion(pyr, cells, 0.2, b);
        EXPECT_EQ(a.code.data, b.code.data) << "cells of " << cell << ", " << threads << " threads";
        EXPECT_EQ(a.removed, b.removed);
        EXPECT_EQ(a.kept, b.kept);
        EXPECT_GT(a.removed, 100u);
      }
      set_thread_count(0);
    }
  }
  {
    LevelMap cells, per;
    level_map_depth(img, pyr, 30, 7, cells);  // p = 30: levels 1 to 3 at these depths
    EXPECT_EQ(cells.cell, 8);
    per.level = per_pixel_levels(cells, pyr);
    std::set<uint8_t> distinct(per.level.data.begin(), per.level.data.end());
    EXPECT_GE(distinct.size(), 3u);
    for (int threads : {1, 2}) {
      set_thread_count(threads);
      OcclusionMask a, b;
      estimate_occlusion(pyr, per, 0.2, a);
      estimate_occlusion(pyr, cells, 0.2, b);
      EXPECT_EQ(a.code.data, b.code.data) << "depth rule, " << threads << " threads";
      EXPECT_GT(a.removed, 100u);
    }
    set_thread_count(0);
  }
  LevelMap small;
  small.level.resize(10, 10, 0);
  OcclusionMask m;
  EXPECT_THROW(estimate_occlusion(pyr, small, 0.2, m), Error);
  small.cell = 16;
  small.cells.resize(2, 2, 0);
  EXPECT_THROW(estimate_occlusion(pyr, small, 0.2, m), Error);
}

// ---- fill

namespace {

// Projects `c`, keeps every point (then lets `edit` change the mask), and
// fills with the points' colors (or gray when the cloud has none).
struct FillRun {
  PointImage img;
  OcclusionMask mask;
  Image<Vec3f> albedo;
  FillScratch scratch;
  FilledImage out;
  FillRun(const PointCloud& c, const Camera& cam) {
    project(c, cam, img);
    keep_all(img, mask);
    pixel_albedo(c, img, c.has_color() ? AlbedoSource::Color : AlbedoSource::Gray, 0, 1, albedo);
  }
  const FilledImage& run(const FillOptions& o = FillOptions{}) {
    fill(img, mask, albedo, o, scratch, out);
    return out;
  }
};

}  // namespace

TEST(Fill, KeepsKnownPixelsAndFillsAHole) {
  // A constant plane (depth 2, albedo 0.5) with a 6x6 hole: the hole gets the
  // same depth and color; known pixels keep theirs exactly.
  PointCloud c;
  const Camera cam = axis_camera(32, 32, 32);
  add_plane(c, cam, 2.0, 1);
  PointCloud holed;
  for (size_t i = 0; i < c.size(); ++i) {
    const int x = int(i % 32), y = int(i / 32);
    if (x >= 10 && x < 16 && y >= 12 && y < 18) continue;
    holed.positions.push_back(c.positions[i]);
    holed.colors.push_back(pack_rgb(128, 128, 128));
  }
  FillRun f(holed, cam);
  const FilledImage& out = f.run();
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) {
      ASSERT_NEAR(out.depth.at(x, y), 2.0f, 1e-5) << x << "," << y;
      ASSERT_NEAR(out.color.at(x, y).x, 128 / 255.0f, 1e-5) << x << "," << y;
      ASSERT_NEAR(out.weight.at(x, y), 1.0f, 1e-5) << x << "," << y;
    }
}

TEST(Fill, InterpolatesBetweenTwoValues) {
  // Left half depth 2, right half depth 4, a gap column between: the gap gets
  // a value between them; removed pixels are not sources.
  PointCloud c;
  const Camera cam = axis_camera(16, 8, 16);
  add_plane(c, cam, 2.0, 1, 0, 0, 7, 8);
  add_plane(c, cam, 4.0, 1, 9, 0, 16, 8);
  add_plane(c, cam, 9.0, 1, 7, 0, 9, 8);  // will be marked removed
  FillRun f(c, cam);
  for (int y = 0; y < 8; ++y) f.mask.code.at(7, y) = f.mask.code.at(8, y) = kMaskRemoved;
  const FilledImage& out = f.run();
  EXPECT_FLOAT_EQ(out.depth.at(3, 3), 2.0f);
  EXPECT_FLOAT_EQ(out.depth.at(12, 3), 4.0f);
  for (int x : {7, 8}) {
    EXPECT_GT(out.depth.at(x, 3), 2.0f);
    EXPECT_LT(out.depth.at(x, 3), 4.0f);
  }
}

TEST(Fill, NothingKeptMeansNothingFilled) {
  PointCloud c;
  const Camera cam = axis_camera(8, 8, 8);
  add_plane(c, cam, 2.0, 1);
  FillRun f(c, cam);
  for (auto& v : f.mask.code.data) v = kMaskRemoved;
  const FilledImage& out = f.run();
  for (float d : out.depth.data) EXPECT_EQ(d, 0.0f);
  for (float w : out.weight.data) EXPECT_EQ(w, 0.0f);
}

TEST(Fill, FillLevelsBoundTheReach) {
  // One point in a 64x64 image: with 2 levels only pixels within a few
  // pixels are reached; with 8 levels, the whole image.
  PointCloud c;
  const Camera cam = axis_camera(64, 64, 64);
  add_plane(c, cam, 2.0, 1, 0, 0, 1, 1);
  FillRun f(c, cam);
  FillOptions fo;
  fo.background_sectors = 0;  // no background test: reach only
  fo.levels = 2;
  const FilledImage& out = f.run(fo);
  EXPECT_GT(out.weight.at(1, 1), 0.0f);
  EXPECT_EQ(out.weight.at(20, 20), 0.0f);
  EXPECT_EQ(out.depth.at(63, 63), 0.0f);
  fo.levels = 8;
  f.run(fo);
  EXPECT_FLOAT_EQ(out.depth.at(63, 63), 2.0f);
}

TEST(Fill, BackgroundStaysEmptyHolesAreFilled) {
  // A square object (pixels 16..47) with a 4x4 hole in it, on an empty
  // background: the hole is filled, the background around stays unfilled.
  PointCloud c;
  const Camera cam = axis_camera(64, 64, 64);
  for (int y = 16; y < 48; ++y)
    for (int x = 16; x < 48; ++x)
      if (!(x >= 30 && x < 34 && y >= 30 && y < 34)) add_plane(c, cam, 2.0, 1, x, y, x + 1, y + 1);
  FillRun f(c, cam);
  const FilledImage& out = f.run();
  EXPECT_NEAR(out.depth.at(31, 31), 2.0f, 1e-5) << "the hole is filled";
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const bool inside = x >= 16 && x < 48 && y >= 16 && y < 48;
      if (!inside) {
        ASSERT_EQ(out.weight.at(x, y), 0.0f) << x << "," << y << " is background";
      }
    }
  // The same empty pixels with the test off are filled.
  FillOptions all;
  all.background_sectors = 0;
  f.run(all);
  EXPECT_GT(out.weight.at(10, 10), 0.0f);
}

TEST(Fill, BackgroundTestMatchesABruteForceOne) {
  // Random sparse points in the left part of a 70x45 image (so both holes
  // and background occur), then also along its right and bottom edges
  // (whose odd last columns and rows are blocks of one or two pixels on the
  // levels above): the fill's background decision for every empty pixel
  // equals a direct count of closed sectors.
  for (bool edges : {false, true}) {
  SCOPED_TRACE(edges ? "points at the edges too" : "points on the left");
  std::mt19937 rng(9);
  const Camera cam = axis_camera(70, 45, 50);
  PointCloud c;
  for (int i = 0; i < 700; ++i) {
    const int x = int(rng() % 22), y = int(rng() % 45);
    add_plane(c, cam, 2.0, 1, x, y, x + 1, y + 1);
  }
  if (edges)
    for (int i = 0; i < 60; ++i) {
      const bool right = i % 2 == 0;
      const int x = right ? 69 : 30 + int(rng() % 40), y = right ? int(rng() % 45) : 44;
      add_plane(c, cam, 2.0, 1, x, y, x + 1, y + 1);
    }
  FillRun f(c, cam);
  for (int levels : {0, 1, 4})
    for (int sectors : {3, 7}) {
  FillOptions o;
  o.background_levels = levels;
  o.background_sectors = sectors;
  f.run(o);
  SCOPED_TRACE("levels " + std::to_string(levels) + ", sectors " + std::to_string(sectors));
  const int top = std::min(o.background_levels, int(f.scratch.w.size()) - 1);
  auto occupied = [&](int k, int cx, int cy) {  // any point in the 2^k block
    for (int y = cy << k; y < std::min(45, (cy + 1) << k); ++y)
      for (int x = cx << k; x < std::min(70, (cx + 1) << k); ++x)
        if (f.mask.code.at(x, y) != kMaskEmpty) return true;
    return false;
  };
  const int dx[8] = {-1, 0, 1, 1, 1, 0, -1, -1}, dy[8] = {-1, -1, -1, 0, 1, 1, 1, 0};
  size_t background = 0, empty = 0;
  for (int y = 0; y < 45; ++y)
    for (int x = 0; x < 70; ++x) {
      if (f.mask.code.at(x, y) != kMaskEmpty) continue;
      ++empty;
      const int tw = (70 + (1 << top) - 1) >> top, th = (45 + (1 << top) - 1) >> top;
      int inside = 0, closed = 0;
      for (int d = 0; d < 8; ++d) {
        const int tx = (x >> top) + dx[d], ty = (y >> top) + dy[d];
        if (tx < 0 || ty < 0 || tx >= tw || ty >= th) continue;
        ++inside;
        bool cl = false;
        for (int k = 0; k <= top && !cl; ++k) {
          const int w = (70 + (1 << k) - 1) >> k, h = (45 + (1 << k) - 1) >> k;
          const int nx = (x >> k) + dx[d], ny = (y >> k) + dy[d];
          cl = nx >= 0 && ny >= 0 && nx < w && ny < h && occupied(k, nx, ny);
        }
        closed += cl;
      }
      const bool expect_bg = 8 * closed < o.background_sectors * inside;
      background += expect_bg;
      ASSERT_EQ(f.scratch.background.at(x, y) != 0, expect_bg) << x << "," << y;
    }
  EXPECT_GT(background, edges ? 50u : 100u);
  EXPECT_LT(background, empty) << "holes occur too";
    }
  }
}

// Every channel value 0..255 of a color decodes, in the vector paths of
// the fill and its level-1 pull, to decode_color's float bit for bit: kept
// pixels keep their albedo, and each level-1 texel of four kept children of
// one color is that color. (A product by 1/255 in place of the division
// differs for 126 of the 256 values.)
// The fill's vector kernels shade a kept pixel (weight 1) of a color cloud
// from its color word's bytes, without decoding them (mix_lanes in
// src/cpu/mix_lanes.inl): that gives the shading's bytes only because
// to8(bg (1 - 1) + (c / 255) 1) is c for every byte c. Checked here for
// every byte in each channel and a few backgrounds, through shade() (each
// width's row kernel, or the per-pixel loop) on the decoded colors.
TEST(Fill, KeptColorsShadeToTheirBytes) {
  const int W = 256, H = 3;
  FilledImage f;
  f.depth.resize(W, H, 1.0f);
  f.weight.resize(W, H, 1.0f);
  f.color.resize(W, H, Vec3f{});
  std::vector<uint32_t> words;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const uint8_t v = uint8_t(x), u = uint8_t(255 - x);
      const uint32_t word = y == 0 ? pack_rgb(v, u, v) : y == 1 ? pack_rgb(u, v, u) : pack_rgb(v, v, u);
      words.push_back(word);
      f.color.at(x, y) = decode_color(word);
    }
  for (bool wide : {false, true}) {
    if (wide && !wide_simd_supported()) continue;
    const WideSimd lanes(wide);
    for (Rgb8 bg : {Rgb8{0, 0, 0}, Rgb8{255, 255, 255}, Rgb8{20, 200, 90}}) {
      SCOPED_TRACE(std::string(wide ? "16 lanes" : "8 lanes or pixel by pixel") + ", background " +
                   std::to_string(bg.r) + " " + std::to_string(bg.g) + " " + std::to_string(bg.b));
      ShadeOptions so;
      so.background = bg;
      Image<Rgb8> out;
      shade(f, so, out);
      for (int i = 0; i < W * H; ++i) {
        const Rgb8 got = out.data[size_t(i)];
        ASSERT_TRUE(got.r == red(words[size_t(i)]) && got.g == green(words[size_t(i)]) && got.b == blue(words[size_t(i)]))
            << "pixel " << i << ": color " << std::hex << words[size_t(i)] << " shaded to " << int(got.r) << " "
            << int(got.g) << " " << int(got.b);
      }
    }
  }
}

TEST(Fill, ColorsDecodeToTheDivisionsBits) {
  const Camera cam = axis_camera(544, 8, 100);
  PointCloud c;
  add_plane(c, cam, 2.0, 1);
  for (size_t i = 0; i < c.size(); ++i) {
    const uint32_t x = uint32_t(i % 544), v = (x / 2) % 256;  // pairs of columns alike, for the pull
    c.colors[i] = pack_rgb(uint8_t(v), uint8_t((v * 7) % 256), uint8_t(255 - v));
  }
  PointImage img;
  project(c, cam, img, nullptr, nullptr, Payload::Index);
  OcclusionMask mask;
  keep_all(img, mask);
  PixelAlbedo albedo;
  pixel_albedo(c, img, AlbedoSource::Color, 0, 1, albedo);
  for (bool wide : {false, true}) {
    if (wide && !wide_simd_supported()) continue;
    SCOPED_TRACE(wide ? "16 lanes" : "8 lanes or pixel by pixel");
    const WideSimd lanes(wide);
    FillScratch scratch;
    FilledImage out;
    fill(img, mask, albedo, FillOptions{}, scratch, out);
    std::set<uint32_t> values;
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const uint32_t word = albedo.word.at(x, y);
        const Vec3f want = decode_color(word), got = out.color.at(x, y);
        ASSERT_TRUE(same_bits(got.x, want.x) && same_bits(got.y, want.y) && same_bits(got.z, want.z))
            << "pixel " << x << ", " << y << ": color " << std::hex << word;
        values.insert(red(word));
        if (x % 2 == 0 && y % 2 == 0) {
          const std::array<float, 4>& t = scratch.v[1].at(x / 2, y / 2);
          ASSERT_TRUE(same_bits(t[0], want.x) && same_bits(t[1], want.y) && same_bits(t[2], want.z)) << "texel " << x / 2;
        }
      }
    EXPECT_EQ(values.size(), 256u);
  }
}

// pixel_albedo's words, gathered 16 (AVX-512) or 8 (AVX2) pixels at a time
// or pixel by pixel, against the formulas (131 x 97 pixels: not a multiple
// of either): the point's color, or its intensity mapped to 0..1 as
// (i - imin) x (1 / (imax - imin)) and clamped (NaN kept), where a pixel
// has one.
TEST(Fill, AlbedoWordsAreTheFormulas) {
  PointCloud c = random_cube(30000, -1, 1, 6, true);
  std::mt19937 rng(2);
  for (size_t i = 0; i < c.size(); ++i) {
    c.colors.push_back(uint32_t(rng()) & 0xffffffu);
    c.intensity.push_back(i % 97 == 0 ? NAN : float(rng() % 3000) - 1000.0f);
  }
  const Camera cam = look_at({0.2, -2.2, 0.3}, {0, 0, 0}, {0, 0, 1}, 60, 131, 97);
  PointImage img;
  project(c, cam, img);
  for (bool wide : {false, true}) {
    if (wide && !wide_simd_supported()) continue;
    const WideSimd mode(wide);
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity}) {
      PixelAlbedo got;
      pixel_albedo(c, img, source, 0.0f, 1000.0f, got);
      size_t points = 0, clamped = 0, nan = 0;
      for (size_t i = 0; i < img.index.size(); ++i) {
        const uint32_t idx = img.index.data[i];
        if (idx == kNoPoint) continue;
        ++points;
        const uint32_t want = source == AlbedoSource::Color
                                  ? c.colors[idx]
                                  : std::bit_cast<uint32_t>(std::clamp((c.intensity[idx] - 0.0f) * (1.0f / 1000.0f), 0.0f, 1.0f));
        ASSERT_EQ(got.word.data[i], want) << "pixel " << i << ", source " << int(source) << (wide ? ", wide" : "");
        const float g = std::bit_cast<float>(got.word.data[i]);
        clamped += source == AlbedoSource::Intensity && (g == 0.0f || g == 1.0f);
        nan += source == AlbedoSource::Intensity && std::isnan(g);
      }
      EXPECT_GT(points, 5000u);
      if (source == AlbedoSource::Intensity) {
        EXPECT_GT(clamped, points / 3);
        EXPECT_GT(nan, 0u);
      }
    }
  }
}

// A fill's inputs: a random cloud of w h / per points with colors and
// intensities (from `seed`), projected, tested at level 1.
namespace {
struct FillInputs {
  PointCloud cloud;
  PointImage img;
  DepthPyramid pyr;
  OcclusionMask mask;
};
// `c` seen by `cam`: its point image and mask (the fixed rule at level 1).
FillInputs fill_inputs_of(PointCloud c, const Camera& cam) {
  FillInputs in;
  in.cloud = std::move(c);
  project(in.cloud, cam, in.img);
  build_depth_pyramid(in.img, cam, 4, in.pyr);
  LevelMap lm;
  level_map_fixed(in.img, 1, lm);
  estimate_occlusion(in.pyr, lm, kDefaultThreshold, in.mask);
  return in;
}

FillInputs fill_inputs(int w, int h, int per, unsigned seed) {
  PointCloud c = random_cube(size_t(w) * size_t(h) / size_t(per), -1, 1, 5, true);
  std::mt19937 rng(seed);
  for (size_t i = 0; i < c.size(); ++i) {
    c.colors.push_back(pack_rgb(uint8_t(rng()), uint8_t(rng()), uint8_t(rng())));
    c.intensity.push_back(float(rng() % 1000) / 999.0f);
  }
  return fill_inputs_of(std::move(c), look_at({0.2, -2.2, 0.3}, {0, 0, 0}, {0, 0, 1}, 60, w, h));
}

// Two fills' outputs, to the last bit: depth, weight, color and the
// background test's flags.
void expect_same_fill(const FilledImage& a, const FillScratch& sa, const FilledImage& b, const FillScratch& sb) {
  EXPECT_TRUE(same_bits(a.depth.data, b.depth.data));
  EXPECT_TRUE(same_bits(a.weight.data, b.weight.data));
  EXPECT_TRUE(same_bits(a.color.data, b.color.data));
  EXPECT_EQ(sa.background.data, sb.background.data);
}

// The fill of `in` from its albedo words at 16 lanes (where the CPU has
// them) and 8 (pixel by pixel in a portable build) against pixel by pixel
// from an albedo image of the same colors (which takes the per-pixel path
// in every build): every bit of depth, weight, color, the background flags
// and the pull-push pyramid. `sb` and `b`: the last lane path's.
void expect_fill_paths_agree(const FillInputs& in, AlbedoSource source, int sectors, int levels, FillScratch& sb,
                             FilledImage& b, int background_levels = FillOptions{}.background_levels) {
  const PointCloud& c = in.cloud;
  const PointImage& img = in.img;
  PixelAlbedo albedo;
  pixel_albedo(c, img, source, 0, 1, albedo);
  // The words of pixels without a point are unspecified: garbage there
  // must not reach the fill.
  if (source != AlbedoSource::Gray)
    for (size_t i = 0; i < img.index.size(); ++i)
      if (img.index.data[i] == kNoPoint) albedo.word.data[i] = 0x7fc0dead;
  Image<Vec3f> colors;
  pixel_albedo(c, img, source, 0, 1, colors);
  FillOptions o;
  o.background_sectors = sectors;
  o.levels = levels;
  o.background_levels = background_levels;
  FillScratch sa;
  FilledImage a;
  {
    const WideSimd narrow(false);
    fill(img, in.mask, colors, o, sa, a);  // pixel by pixel
  }
  for (bool wide : {false, true}) {
    if (wide && !wide_simd_supported()) continue;
    SCOPED_TRACE(wide ? "16 lanes" : "8 lanes (pixel by pixel in a portable build)");
    const WideSimd mode(wide);
    fill(img, in.mask, albedo, o, sb, b);
    expect_same_fill(a, sa, b, sb);
    for (size_t k = 1; k < sa.w.size(); ++k) {  // the pyramid too
      EXPECT_TRUE(same_bits(sa.w[k].data, sb.w[k].data)) << "level " << k;
      EXPECT_TRUE(same_bits(sa.v[k].data, sb.v[k].data)) << "level " << k;
    }
  }
}
}  // namespace

// Level 1 of the pull and the level-0 pass 16 (AVX-512) or 8 (AVX2) pixels
// at a time, from the albedo words, against pixel by pixel
// (expect_fill_paths_agree), for each albedo source, with and without the
// background test, at widths that are and are not multiples of 8 and 16,
// with kept, removed and empty pixels, holes and background.
TEST(Fill, EveryPathGivesThePixelByPixelBits) {
  // Half a point a pixel, and a sparse cloud whose holes are filled from
  // the levels above 1 (pulled and pushed 4 or 2 texels a register).
  for (int per : {2, 24})
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{131, 97}, {256, 160}, {203, 120}}) {
    const FillInputs in = fill_inputs(w, h, per, 7);
    const OcclusionMask& mask = in.mask;
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity, AlbedoSource::Gray})
      for (int sectors : {7, 0})
      for (int levels : {FillOptions{}.levels, 2}) {  // 2: pixels whose parents have no weight
        SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + ", 1/" + std::to_string(per) + " point a pixel, source " +
                     std::to_string(int(source)) + ", sectors " + std::to_string(sectors) + ", levels " +
                     std::to_string(levels));
        FillScratch sb;
        FilledImage b;
        expect_fill_paths_agree(in, source, sectors, levels, sb, b);
        // Every case occurs: kept, removed, filled holes, background.
        size_t removed = 0, filled = 0, background = 0, unreached = 0;
        for (size_t i = 0; i < mask.code.size(); ++i) {
          removed += mask.code.data[i] == kMaskRemoved;
          filled += mask.code.data[i] != kMaskKept && b.weight.data[i] > 0;
          background += sb.background.data[i] != 0;
          unreached += !(b.weight.data[i] > 0) && sb.background.data[i] == 0;
        }
        if (levels == 2) {  // sparse, no background test: holes that level 1 does not reach
          if (per > 2 && sectors == 0) {
            EXPECT_GT(unreached, size_t(w * h / 100));
          }
          continue;
        }
        if (per > 2) {  // sparse: mostly holes, filled from levels 2 and up
          EXPECT_LT(mask.kept, size_t(w * h / 20));
          EXPECT_GT(filled, size_t(w * h / 4));
          continue;
        }
        EXPECT_GT(mask.kept, size_t(w * h / 10));
        EXPECT_GT(removed, size_t(w * h / 20));
        EXPECT_GT(filled, size_t(w * h / 4));
        if (sectors > 0) {
          EXPECT_GT(background, size_t(w * h / 50));
        }
      }
  }
}

// A plane in front of the cloud, a point on every pixel of its part of
// the image: groups of pixels all kept (which the level-0 pass takes
// without the push), beside groups with holes, empty pixels and
// background, each as pixel by pixel.
TEST(Fill, GroupsOfKeptPixelsGiveThePixelByPixelBits) {
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{131, 97}, {256, 160}}) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    PointCloud cube = random_cube(size_t(w) * size_t(h) / 2, -1, 1, 5, true);
    for (Vec3f& p : cube.positions) p.z += 3;  // depths 2 to 4
    const Camera cam = axis_camera(w, h, w);
    add_plane(cube, cam, 1.5, 1, 3, 5, w / 2, h - 7);  // (its colors pushed too)
    std::mt19937 rng(5);
    cube.colors.resize(cube.size());
    for (auto& col : cube.colors) col = pack_rgb(uint8_t(rng()), uint8_t(rng()), uint8_t(rng()));
    for (size_t i = 0; i < cube.size(); ++i) cube.intensity.push_back(float(rng() % 1000) / 999.0f);
    const FillInputs in = fill_inputs_of(std::move(cube), cam);
    const PointCloud& c = in.cloud;
    size_t all_kept = 0, mixed = 0;
    for (int y = 0; y < h; ++y)
      for (int x0 = 0; x0 + 16 <= w; x0 += 16) {
        const uint8_t* g = &in.mask.code.at(x0, y);
        const auto k = std::count(g, g + 16, uint8_t(kMaskKept));
        all_kept += k == 16;
        mixed += k > 0 && k < 16;
      }
    EXPECT_GT(all_kept, size_t(w * h / 16 / 5));
    EXPECT_GT(mixed, size_t(w * h / 16 / 5));
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity, AlbedoSource::Gray})
      for (int sectors : {7, 0}) {
        SCOPED_TRACE("source " + std::to_string(int(source)) + ", sectors " + std::to_string(sectors));
        FillScratch sb;
        FilledImage b;
        expect_fill_paths_agree(in, source, sectors, FillOptions{}.levels, sb, b);
        // Shaded in the same pass (the groups all kept shaded from their
        // registers): shade()'s bytes from fill()'s output.
        PixelAlbedo albedo;
        pixel_albedo(c, in.img, source, 0, 1, albedo);
        FillOptions fo;
        fo.background_sectors = sectors;
        ShadeOptions so;
        so.background = Rgb8{20, 200, 90};
        for (bool wide : {false, true}) {
          if (wide && !wide_simd_supported()) continue;
          const WideSimd mode(wide);
          FillScratch s1, s2;
          FilledImage f1, f2;
          Image<float> l1, l2;
          Image<Rgb8> want, got;
          fill(in.img, in.mask, albedo, fo, s1, f1);
          shade(f1, so, l1, want);
          fill_and_shade(in.img, in.mask, albedo, fo, so, s2, l2, f2, got);
          EXPECT_EQ(got.data, want.data) << (wide ? "16 lanes" : "8 lanes");
          EXPECT_TRUE(same_bits(f1.depth.data, f2.depth.data));
        }
      }
  }
}

// With FillOptions::depth false: fill() (from albedo words, and pixel by
// pixel from an albedo image) writes no depth (FilledImage::depth empty,
// its storage gone), and its weight, color and background flags are the
// same bits as with it; fill_and_shade's bytes are the same, with no depth
// without lighting and the same depths with it (the lighting reads them).
// At the width the caller set (WideSimd).
void expect_same_without_depth(const FillInputs& in, const PixelAlbedo& albedo, FillOptions fo, ShadeOptions so) {
  fo.depth = true;
  FillOptions nd = fo;
  nd.depth = false;
  Image<Vec3f> colors;
  pixel_albedo(in.cloud, in.img, albedo.source, 0, 1, colors);
  for (bool words : {true, false}) {
    SCOPED_TRACE(words ? "albedo words" : "pixel by pixel");
    FillScratch s1, s2;
    FilledImage a, b;
    b.depth.reshape(7, 3);  // storage that goes
    if (words) {
      fill(in.img, in.mask, albedo, fo, s1, a);
      fill(in.img, in.mask, albedo, nd, s2, b);
    } else {
      fill(in.img, in.mask, colors, fo, s1, a);
      fill(in.img, in.mask, colors, nd, s2, b);
    }
    ASSERT_EQ(a.depth.size(), in.img.depth.size());
    EXPECT_TRUE(b.depth.data.empty());
    EXPECT_EQ(b.depth.data.capacity(), 0u);
    EXPECT_EQ(b.depth.width, 0);
    EXPECT_TRUE(same_bits(a.weight.data, b.weight.data));
    EXPECT_TRUE(same_bits(a.color.data, b.color.data));
    EXPECT_EQ(s1.background.data, s2.background.data);
  }
  for (bool edl : {false, true}) {
    SCOPED_TRACE(edl ? "shaded with lighting" : "shaded");
    so.edl = edl;
    FillScratch s1, s2;
    FilledImage a, b;
    Image<float> l1, l2;
    Image<Rgb8> want, got;
    fill_and_shade(in.img, in.mask, albedo, fo, so, s1, l1, a, want);
    fill_and_shade(in.img, in.mask, albedo, nd, so, s2, l2, b, got);
    EXPECT_EQ(got.data, want.data);
    if (edl)
      EXPECT_TRUE(same_bits(a.depth.data, b.depth.data));
    else
      EXPECT_TRUE(b.depth.data.empty());
  }
}

// The fill from the pyramid's level 0 (what the Renderer runs after an
// occlusion test): the same bits as from the point image, filled alone and
// shaded in the same pass, with and without eye-dome lighting, for every
// albedo and both widths. Level 0 holds +inf where the point image holds 0
// (no point), so a read of any pixel not kept would show. A pyramid that
// is not the mask's size is refused.
TEST(Fill, FromThePyramidsLevel0GivesTheSameBits) {
  for (const auto& [w, h, per] : std::vector<std::array<int, 3>>{{64, 48, 2}, {203, 150, 3}, {37, 5, 1}}) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    const FillInputs in = fill_inputs(w, h, per, 13);
    const auto count = [&](uint8_t code) { return std::count(in.mask.code.data.begin(), in.mask.code.data.end(), code); };
    EXPECT_GT(count(kMaskKept), 0);
    EXPECT_GT(count(kMaskRemoved), 0);
    ASSERT_GT(count(kMaskEmpty), 0);
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity, AlbedoSource::Gray}) {
      PixelAlbedo albedo;
      pixel_albedo(in.cloud, in.img, source, 0, 1, albedo);
      for (bool wide : {false, true}) {
        if (wide && !wide_simd_supported()) continue;
        const WideSimd mode(wide);
        SCOPED_TRACE("source " + std::to_string(int(source)) + (wide ? ", 16 lanes" : ", 8 lanes"));
        FillOptions fo;
        FillScratch s1, s2;
        FilledImage a, b;
        fill(in.img, in.mask, albedo, fo, s1, a);
        fill(in.pyr, in.mask, albedo, fo, s2, b);
        expect_same_fill(a, s1, b, s2);
        for (bool edl : {false, true}) {
          ShadeOptions so;
          so.edl = edl;
          so.background = Rgb8{20, 200, 90};
          Image<float> l1, l2;
          Image<Rgb8> want, got;
          FilledImage f1, f2;
          fill_and_shade(in.img, in.mask, albedo, fo, so, s1, l1, f1, want);
          fill_and_shade(in.pyr, in.mask, albedo, fo, so, s2, l2, f2, got);
          EXPECT_EQ(got.data, want.data) << (edl ? "with" : "without") << " lighting";
          EXPECT_TRUE(same_bits(f1.depth.data, f2.depth.data));
        }
        expect_same_without_depth(in, albedo, fo, ShadeOptions{});
      }
    }
    PixelAlbedo albedo;
    pixel_albedo(in.cloud, in.img, AlbedoSource::Color, 0, 1, albedo);
    FillScratch s;
    FilledImage f;
    DepthPyramid other;
    EXPECT_THROW(fill(other, in.mask, albedo, FillOptions{}, s, f), Error);  // no levels
    build_depth_pyramid(in.img, axis_camera(w, h, w), 2, other);
    other.z[0].reshape(w + 1, h);
    EXPECT_THROW(fill(other, in.mask, albedo, FillOptions{}, s, f), Error);
    Image<float> l;
    Image<Rgb8> out;
    EXPECT_THROW(fill_and_shade(other, in.mask, albedo, FillOptions{}, ShadeOptions{}, s, l, f, out), Error);
  }
}

// A scan in a mostly empty image: three clusters of points, one behind a
// plane with holes (so that some of its points are removed). The level-0
// pass takes the groups whose level-1 cells are near no point as
// background without their test, and the push leaves the texels that no
// pixel that is filled reads (FillOptions::push_every_texel false): both
// as pixel by pixel (expect_fill_paths_agree), and every output as with
// every texel pushed, filled and shaded, for background tests that allow
// the shortcuts and for those that do not (no test, a top level of 0, an
// image whose top level is one cell).
TEST(Fill, AroundAScanSkipsOnlyWhatNoPixelReads) {
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{203, 150}, {256, 160}, {5, 3}}) {
    const Camera cam = axis_camera(w, h, w);
    PointCloud c;
    const float cx[3] = {-0.6f, 0.5f, 0.0f}, cy[3] = {-0.4f, 0.1f, 0.45f}, cz[3] = {3.0f, 3.5f, 2.5f};
    for (int k = 0; k < 3; ++k) {
      const PointCloud q = random_cube(size_t(w) * size_t(h) / 40 + 10, -0.15f, 0.15f, 20u + unsigned(k), false);
      for (const Vec3f& p : q.positions) c.positions.push_back(Vec3f{p.x + cx[k], p.y + cy[k], p.z + cz[k]});
    }
    // In front of cluster 0 (near pixel (0.3 w, h / 2 - 0.13 w)), a point on every 2nd pixel.
    const int px = int(0.3 * w), py = int(h / 2.0 - 0.13 * w);
    add_plane(c, cam, 1.5, 2, std::max(0, px - 12), std::max(0, py - 10), px + 12, py + 10);
    // In the second image, points at the left and right edges (every 3rd
    // pixel) in rows whose middle is background: the edge groups there take
    // the pixel-by-pixel path for their edge pixel, those above and below
    // (all background) do not. (Not in the first, whose shares of
    // background are checked below.)
    if (w == 256) {
      add_plane(c, cam, 2.0, 3, 0, h / 2 - 8, 6, h / 2 + 8);
      add_plane(c, cam, 2.0, 3, w - 7, h / 2 - 8, w, h / 2 + 8);
    }
    std::mt19937 rng(9);
    c.colors.resize(c.size());
    for (auto& col : c.colors) col = pack_rgb(uint8_t(rng()), uint8_t(rng()), uint8_t(rng()));
    for (size_t i = 0; i < c.size(); ++i) c.intensity.push_back(float(rng() % 1000) / 999.0f);
    const FillInputs in = fill_inputs_of(std::move(c), cam);
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity, AlbedoSource::Gray})
      for (int sectors : {7, 1, 0})
      for (int levels : {FillOptions{}.levels, 3})
      for (int background_levels : {4, 1, 0}) {
        SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + ", source " + std::to_string(int(source)) +
                     ", sectors " + std::to_string(sectors) + ", levels " + std::to_string(levels) +
                     ", background levels " + std::to_string(background_levels));
        FillScratch sb;
        FilledImage b;
        expect_fill_paths_agree(in, source, sectors, levels, sb, b, background_levels);
        PixelAlbedo albedo;
        pixel_albedo(in.cloud, in.img, source, 0, 1, albedo);
        FillOptions fo;
        fo.background_sectors = sectors;
        fo.levels = levels;
        fo.background_levels = background_levels;
        FillOptions every = fo;
        every.push_every_texel = true;
        ShadeOptions so;
        so.background = Rgb8{20, 200, 90};
        for (bool wide : {false, true}) {
          if (wide && !wide_simd_supported()) continue;
          SCOPED_TRACE(wide ? "16 lanes" : "8 lanes");
          const WideSimd mode(wide);
          FillScratch s1, s2;
          FilledImage f1, f2;
          fill(in.img, in.mask, albedo, every, s1, f1);
          fill(in.img, in.mask, albedo, fo, s2, f2);
          expect_same_fill(f1, s1, f2, s2);
          Image<float> l1, l2;
          Image<Rgb8> shaded_every, shaded;
          fill_and_shade(in.img, in.mask, albedo, every, so, s1, l1, f1, shaded_every);
          fill_and_shade(in.img, in.mask, albedo, fo, so, s2, l2, f2, shaded);
          EXPECT_EQ(shaded_every.data, shaded.data);
          {
            // And they are shade()'s bytes of fill()'s output (the groups
            // of open cells shaded as background in the one pass).
            FillScratch s3;
            FilledImage f3;
            Image<float> l3;
            Image<Rgb8> want;
            fill(in.img, in.mask, albedo, fo, s3, f3);
            shade(f3, so, l3, want);
            EXPECT_EQ(want.data, shaded.data);
            // Its depths and background test too (the runs of background
            // pixels written in straight stores).
            EXPECT_TRUE(same_bits(f3.depth.data, f2.depth.data));
            EXPECT_EQ(s3.background.data, s2.background.data);
          }
          expect_same_without_depth(in, albedo, fo, so);  // (the runs of background: no depths stored)
          if (w != 203 || sectors != 7 || levels != FillOptions{}.levels || background_levels != 4) continue;
          // The case the shortcuts are for: most pixels background, most
          // level-1 cells near no point, most texels of level 1 not read,
          // and the pyramid left as pulled where they are not.
          size_t background = 0, open = 0, unread = 0, differ = 0;
          for (uint8_t v : s2.background.data) background += v != 0;
          for (uint8_t v : s2.near1.data) open += v == 0;
          for (uint8_t v : s2.read[1].data) unread += v == 0;
          for (size_t i = 0; i < s1.w[1].size(); ++i) differ += !same_bits(s1.w[1].data[i], s2.w[1].data[i]);
          EXPECT_GT(background, size_t(w * h / 2));
          EXPECT_GT(open, s2.near1.size() / 2);
          EXPECT_GT(unread, s2.read[1].size() / 2);
          EXPECT_GT(differ, s2.read[1].size() / 4);
          EXPECT_GT(in.mask.removed, 20u);
        }
      }
  }
}

// Filled and shaded in one pass: shade()'s bytes from fill()'s output and
// fill()'s depth, the filled weight and color not kept (their storage
// released), on 1 and 2 threads, and on 2 with thread 0 slowed so that the
// other takes its rows (each thread shades from a row of its own: one row
// for both fails this); with eye-dome lighting, fill() and shade() as they
// are.
TEST(Fill, AndShadeInOnePassGiveFillThenShade) {
  size_t partial = 0;  // pixels of weight strictly between 0 and 1 (the background mixed in)
  for (int per : {2, 24})
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{131, 97}, {256, 160}}) {
    const FillInputs in = fill_inputs(w, h, per, 11);
    const PointCloud& c = in.cloud;
    const PointImage& img = in.img;
    const OcclusionMask& mask = in.mask;
    for (AlbedoSource source : {AlbedoSource::Color, AlbedoSource::Intensity, AlbedoSource::Gray})
      for (int levels : {FillOptions{}.levels, 2})
      for (bool edl : {false, true})
        for (int threads : {1, 2, -2}) {  // -2: two threads, thread 0 slowed
          SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + ", 1/" + std::to_string(per) +
                       " point a pixel, source " + std::to_string(int(source)) + ", levels " + std::to_string(levels) +
                       (edl ? ", lighting, " : ", ") + std::to_string(std::abs(threads)) + " threads" +
                       (threads < 0 ? ", thread 0 slowed" : ""));
          PixelAlbedo albedo;
          pixel_albedo(c, img, source, 0, 1, albedo);
          FillOptions fo;
          fo.levels = levels;
          fo.background_sectors = levels == 2 ? 0 : fo.background_sectors;
          ShadeOptions so;
          so.edl = edl;
          so.background = Rgb8{20, 200, 90};  // mixed into the partly filled pixels
          FillScratch sa, sb;
          FilledImage a;
          Image<float> la, lb;
          Image<Rgb8> want, got;
          fill(img, mask, albedo, fo, sa, a);
          shade(a, so, la, want);
          FilledImage b;
          b.weight.resize(w, h, 0.5f);  // storage that the one pass must release
          b.color.resize(w, h, Vec3f{0.5f, 0.5f, 0.5f});
          got.resize(w, h, Rgb8{1, 2, 3});
          set_thread_count(std::abs(threads));
          g_steal_test_delay_us = threads < 0 ? 200 : 0;
          fill_and_shade(img, mask, albedo, fo, so, sb, lb, b, got);
          g_steal_test_delay_us = 0;
          set_thread_count(0);
          ASSERT_EQ(got.width, w);
          ASSERT_EQ(got.height, h);
          EXPECT_EQ(got.data, want.data);
          EXPECT_EQ(std::memcmp(a.depth.data.data(), b.depth.data.data(), a.depth.size() * sizeof(float)), 0);
          EXPECT_EQ(sa.background.data, sb.background.data);
          if (edl) {
            EXPECT_EQ(a.weight.data, b.weight.data);
          } else {
            EXPECT_EQ(b.weight.data.capacity(), 0u);
            EXPECT_EQ(b.color.data.capacity(), 0u);
          }
          for (float v : a.weight.data) partial += v > 0 && v < 1;
        }
  }
  EXPECT_GT(partial, size_t(1000));
}

// ---- shade

TEST(Shade, EdlDarkensTheFarSideOfAStepOnly) {
  FilledImage f;
  f.depth.resize(8, 4, 2.0f);
  f.weight.resize(8, 4, 1.0f);
  f.color.resize(8, 4, Vec3f{1, 1, 1});
  for (int y = 0; y < 4; ++y)
    for (int x = 4; x < 8; ++x) f.depth.at(x, y) = 4.0f;
  ShadeOptions o;
  o.edl = true;
  Image<Rgb8> out;
  shade(f, o, out);
  EXPECT_EQ(out.at(1, 1).r, 255);  // flat near side
  EXPECT_EQ(out.at(3, 1).r, 255);  // near side of the step: no shadow
  EXPECT_LT(out.at(4, 1).r, 128);  // far side of the step: dark
  EXPECT_EQ(out.at(6, 1).r, 255);  // flat far side
}

// The log depths live in a ring of rows per thread: any thread count and
// radius gives the image of a direct computation over the whole image.
// edl_log2 and edl_shadow against std::log2 and std::exp in double, over
// every 97th float of the ranges that matter (and a few outside).
TEST(Shade, EdlFunctionsAreWithinTheirBounds) {
  double worst_log = 0, worst_exp = 0;
  for (uint32_t b = std::bit_cast<uint32_t>(FLT_MIN); b < std::bit_cast<uint32_t>(INFINITY); b += 97) {
    const float z = std::bit_cast<float>(b);
    const double want = std::log2(double(z));
    worst_log = std::max(worst_log, std::abs(edl_log2(z) - want) / std::max(1.0, std::abs(want)));
  }
  EXPECT_LE(worst_log, 2e-7);
  EXPECT_EQ(edl_log2(FLT_MIN / 4), -126.0f);  // below FLT_MIN: FLT_MIN
  EXPECT_EQ(edl_log2(1.0f), 0.0f);
  EXPECT_EQ(edl_log2(8.0f), 3.0f);
  for (float strength : {1.0f, 80.0f, 300.0f}) {
    for (uint32_t b = 0; b <= std::bit_cast<uint32_t>(100.0f); b += 89) {
      const float sum = std::bit_cast<float>(b);
      const double want = std::exp(-double(strength) * double(sum) / 8.0);
      const float got = edl_shadow(sum, strength);
      if (want < 1e-37) {  // below 2^-125: the floor
        EXPECT_LE(got, 1e-37f) << sum;
        continue;
      }
      worst_exp = std::max(worst_exp, std::abs(got - want) / want / std::max(1.0, -std::log(want)));
    }
  }
  EXPECT_LE(worst_exp, 4e-7);
  EXPECT_EQ(edl_shadow(0.0f, 80.0f), 1.0f);
  EXPECT_EQ(edl_shadow(-1.0f, 80.0f), 1.0f);
}

// Eye-dome lighting from the ring of log rows, 16 (AVX-512) or 8 (AVX2)
// pixels at a time with the row ends pixel by pixel (vectors of background
// only skipped), or all pixel by pixel in a portable build, against the rule
// written out pixel by pixel with
// edl_log2 and edl_shadow: the same bytes (and the ring's log depths the
// same bits), and within 1 of the bytes that std::log2 and std::exp give.
TEST(Shade, EdlRingMatchesADirectComputation) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> z(0.5f, 6.0f), u(0, 1);
  for (int width : {12, 53, 203}) {  // 12: too narrow for a vector between the row ends
    FilledImage f;
    f.depth.resize(width, 37);
    f.weight.resize(width, 37, 1.0f);
    f.color.resize(width, 37, Vec3f{0.9f, 0.6f, 0.3f});
    for (size_t i = 0; i < f.depth.size(); ++i) {
      // Scattered holes, and a block of background (whole vectors of it,
      // which the kernels skip) with its edge inside vectors.
      const int x = int(i % size_t(width)), y = int(i / size_t(width));
      const bool hole = rng() % 7 == 0 || (x < width / 2 + 3 && y >= 12 && y < 21);
      // Near neighbours of similar depth too, so that the shadows are not
      // all 0 or 1.
      f.depth.data[i] = hole ? 0.0f : i % 3 ? 2.0f + 0.01f * u(rng) : z(rng);
      if (hole) f.weight.data[i] = 0.0f;
      else if (i % 5 == 0) f.weight.data[i] = u(rng);
      f.color.data[i] = Vec3f{u(rng), u(rng), u(rng)};
    }
    for (int r : {1, 3, 8}) {
      ShadeOptions o;
      o.edl = true;
      o.edl_radius = r;
      o.background = Rgb8{30, 0, 200};
      const float bg[3] = {30 / 255.0f, 0.0f, 200 / 255.0f};
      const int H = 37;
      auto to8 = [](float v) { return uint8_t(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); };
      Image<Rgb8> expect(width, H), plain(width, H);  // edl_ functions; std ones
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < width; ++x) {
          const float w = f.weight.at(x, y);
          if (!(w > 0)) {
            expect.at(x, y) = plain.at(x, y) = o.background;
            continue;
          }
          const int dx[8] = {-r, 0, r, r, r, 0, -r, -r}, dy[8] = {-r, -r, -r, 0, r, r, r, 0};
          float sum = 0, std_sum = 0;
          for (int s = 0; s < 8; ++s) {
            const int xx = x + dx[s], yy = y + dy[s];
            if (xx < 0 || yy < 0 || xx >= width || yy >= H) continue;
            const float zn = f.depth.at(xx, yy);
            const float d = edl_log2(f.depth.at(x, y)) - (zn > 0 ? edl_log2(zn) : NAN);
            sum += d > 0 ? d : 0.0f;
            const float e = std::log2(f.depth.at(x, y)) - (zn > 0 ? std::log2(zn) : NAN);
            std_sum += e > 0 ? e : 0.0f;
          }
          const float k = edl_shadow(sum, float(o.edl_strength));
          const float std_k = std::exp(-float(o.edl_strength) * std_sum / 8.0f);
          const Vec3f a = f.color.at(x, y);
          expect.at(x, y) = Rgb8{to8(bg[0] * (1 - w) + a.x * k * w), to8(bg[1] * (1 - w) + a.y * k * w),
                                 to8(bg[2] * (1 - w) + a.z * k * w)};
          plain.at(x, y) = Rgb8{to8(bg[0] * (1 - w) + a.x * std_k * w), to8(bg[1] * (1 - w) + a.y * std_k * w),
                                to8(bg[2] * (1 - w) + a.z * std_k * w)};
        }
      int worst = 0, shadowed = 0;
      for (size_t i = 0; i < expect.size(); ++i) {
        const Rgb8 a = expect.data[i], b = plain.data[i];
        worst = std::max({worst, std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b)});
        shadowed += f.weight.data[i] > 0 && a.r < to8(bg[0] * (1 - f.weight.data[i]) + f.color.data[i].x * f.weight.data[i]);
      }
      EXPECT_LE(worst, 1) << "radius " << r;
      EXPECT_GT(shadowed, int(expect.size()) / 10) << "radius " << r;  // the test has shadows to check
      for (bool wide : {false, true}) {
        if (wide && !wide_simd_supported()) continue;
        const WideSimd mode(wide);
        for (int threads : {1, 2, 3, 7}) {
          set_thread_count(threads);
          Image<Rgb8> out;
          Image<float> scratch;
          shade(f, o, scratch, out);
          if (threads == 1)  // the ring holds the last 2r + 1 rows' log depths: edl_log2's bits
            for (int y = H - 1 - 2 * r; y < H; ++y)
              for (int x = 0; x < width; ++x) {
                const float zz = f.depth.at(x, y);
                ASSERT_EQ(std::bit_cast<uint32_t>(scratch.at(x, y % (2 * r + 1))),
                          std::bit_cast<uint32_t>(zz > 0 ? edl_log2(zz) : NAN))
                    << x << "," << y << ", radius " << r << (wide ? ", wide" : "");
              }
          for (size_t i = 0; i < expect.size(); ++i)
            ASSERT_EQ(out.data[i], expect.data[i]) << "pixel " << i % width << "," << i / width << ", width "
                                                   << width << ", radius " << r << ", " << threads << " threads"
                                                   << (wide ? ", wide" : "");
        }
      }
    }
  }
  set_thread_count(0);
}

// The intensities' gray words skip the rows that no unit of the projection
// reaches (they hold no point, and the words of pixels without one are not
// read): the words of every pixel with a point are those of the full pass
// (row_units cleared), and the skipped rows are left as they were.
TEST(Shade, IntensityWordsSkipRowsNoUnitReaches) {
  PointCloud c = random_cube(20000, -0.3f, 0.3f, 4, false);
  for (Vec3f& p : c.positions) p.z += 4;
  std::mt19937 rng(3);
  for (size_t i = 0; i < c.size(); ++i) c.intensity.push_back(float(rng() % 1000));
  const PointBatches batches = make_batches(c, 256);
  const Camera cam = axis_camera(150, 120, 400);  // the object over about half the rows
  PointImage img;
  project(c, cam, img, nullptr, &batches, Payload::Intensity);
  PointImage full = img;
  full.row_units.clear();
  constexpr uint32_t kUntouched = 0xdeadbeefu;
  PixelAlbedo a, b;
  a.word.resize(cam.width, cam.height, kUntouched);
  pixel_albedo(c, img, AlbedoSource::Intensity, 0, 999, a);
  pixel_albedo(c, full, AlbedoSource::Intensity, 0, 999, b);
  size_t points = 0, skipped = 0;
  for (int y = 0; y < cam.height; ++y) {
    bool untouched = true;
    for (int x = 0; x < cam.width; ++x) {
      untouched &= a.word.at(x, y) == kUntouched;
      if (img.index.at(x, y) == kNoPoint) continue;
      ++points;
      ASSERT_EQ(a.word.at(x, y), b.word.at(x, y)) << x << ", " << y;
    }
    if (img.row_units[size_t(y)] == 0) {
      EXPECT_TRUE(untouched) << "row " << y;
      ++skipped;
    }
  }
  EXPECT_GT(points, 1000u);
  EXPECT_GT(skipped, size_t(cam.height / 4));
}

TEST(Shade, BlendsWithTheBackgroundByWeight) {
  FilledImage f;
  f.depth.resize(2, 1, 1.0f);
  f.weight.resize(2, 1, 0.0f);
  f.color.resize(2, 1, Vec3f{1, 0, 0});
  f.weight.at(1, 0) = 0.5f;
  ShadeOptions o;
  o.background = Rgb8{0, 0, 200};
  Image<Rgb8> out;
  shade(f, o, out);
  EXPECT_EQ(out.at(0, 0), (Rgb8{0, 0, 200}));
  EXPECT_EQ(out.at(1, 0), (Rgb8{128, 0, 100}));
}

// Shading without lighting, 16 (AVX-512) or 8 (AVX2) pixels at a time, or
// pixel by pixel in a portable build, against the formula written out: random weights (a quarter of
// them 0, so background) and colors, at widths that are and are not
// multiples of 8 or 16.
TEST(Shade, WithoutLightingEveryPathGivesTheFormulasBytes) {
  for (int width : {16, 37, 203}) {
    FilledImage f;
    f.depth.resize(width, 5, 1.0f);
    f.weight.resize(width, 5, 0.0f);
    f.color.resize(width, 5, Vec3f{});
    std::mt19937 rng{unsigned(width)};
    std::uniform_real_distribution<float> u(0, 1);
    for (size_t i = 0; i < f.weight.size(); ++i) {
      f.weight.data[i] = rng() % 4 == 0 ? 0.0f : u(rng);
      f.color.data[i] = Vec3f{u(rng), u(rng), u(rng)};
    }
    ShadeOptions o;
    o.edl = false;
    o.background = Rgb8{12, 140, 251};
    auto to8 = [](float v) { return uint8_t(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); };
    for (bool wide : {false, true}) {
      if (wide && !wide_simd_supported()) continue;
      const WideSimd mode(wide);
      Image<Rgb8> out;
      shade(f, o, out);
      const float bg[3] = {12 / 255.0f, 140 / 255.0f, 251 / 255.0f};
      for (size_t i = 0; i < f.weight.size(); ++i) {
        const float w = f.weight.data[i];
        const Vec3f a = f.color.data[i];
        const Rgb8 want = w > 0 ? Rgb8{to8(bg[0] * (1 - w) + a.x * w), to8(bg[1] * (1 - w) + a.y * w),
                                       to8(bg[2] * (1 - w) + a.z * w)}
                                : o.background;
        ASSERT_EQ(out.data[i], want) << "pixel " << i << " of width " << width << (wide ? ", wide" : "");
      }
    }
  }
}

// ---- the whole renderer

TEST(Renderer, MethodNoneRemovesNothing) {
  const Camera cam = axis_camera(64, 64, 64);
  Planes pl = plane_behind_plane(cam, 3);
  Renderer r(pl.cloud);
  RenderOptions o;
  o.method = Method::None;
  const Frame& f = r.render(cam, o);
  EXPECT_EQ(r.stats().removed, 0u);
  for (uint8_t v : f.mask.data) EXPECT_NE(v, kMaskRemoved);
  EXPECT_TRUE(std::isnan(r.stats().param));
}

TEST(Renderer, SameFrameForOneAndTwoThreads) {
  const Camera cam = axis_camera(96, 80, 90);
  Planes pl = plane_behind_plane(cam, 3);
  for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
    RenderOptions o;
    o.method = m;
    Renderer r(pl.cloud);
    set_thread_count(1);
    const Frame a = r.render(cam, o);
    set_thread_count(2);
    const Frame b = r.render(cam, o);
    set_thread_count(0);
    EXPECT_EQ(a.color.data, b.color.data) << method_name(m);
    EXPECT_EQ(a.depth.data, b.depth.data) << method_name(m);
    EXPECT_EQ(a.mask.data, b.mask.data) << method_name(m);
  }
}

// Rows taken from a slow thread's segment (thread 0 sleeps before each of
// its own chunks, so the other takes most of them from the back) give the
// same frames as one thread: every method, with colors, intensity, and
// eye-dome lighting (whose ring of log depths restarts on a taken range).
TEST(Renderer, SameFramesWhenRowsAreTaken) {
  PointCloud c = random_cube(30000, -1, 1, 6, true);
  PointCloud colored = c, gray = c;
  std::mt19937 rng(3);
  for (size_t i = 0; i < c.size(); ++i) {
    colored.colors.push_back(uint32_t(rng()) & 0xffffffu);
    c.intensity.push_back(float(rng() % 500));
  }
  const Camera cam = look_at({0.3, -2.5, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, 131, 97);
  for (const PointCloud* cloud : {&c, &colored, &gray})
    for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
      SCOPED_TRACE(std::string(method_name(m)) + (cloud->has_color() ? ", color" : cloud->has_intensity() ? ", intensity" : ", gray"));
      RenderOptions o;
      o.method = m;
      Renderer r(*cloud);
      set_thread_count(1);
      const Frame a = r.render(cam, o);
      set_thread_count(2);
      g_steal_test_delay_us = 300;
      const Frame b = r.render(cam, o);
      g_steal_test_delay_us = 0;
      set_thread_count(0);
      EXPECT_EQ(a.color.data, b.color.data);
      EXPECT_EQ(a.depth.data, b.depth.data);
      EXPECT_EQ(a.mask.data, b.mask.data);
    }
}

// Every iteration once, for any thread count, range and chunk; thread
// counts no more than the chunks.
TEST(Steal, EveryIterationOnce) {
  for (int threads : {1, 2, 3, 5})
    for (int64_t n : {0, 1, 7, 8, 9, 100, 1001})
      for (int64_t chunk : {1, 3, 8}) {
        set_thread_count(threads);
        std::vector<std::atomic<int>> seen(static_cast<size_t>(n));
        StealSegments steal(n, chunk);
        EXPECT_LE(steal.threads(), std::max<int64_t>(1, (n + chunk - 1) / chunk));
        EXPECT_LE(steal.threads(), threads);
#pragma omp parallel num_threads(steal.threads())
        for (StealRange r(steal); r.next();) {
          EXPECT_LE(r.end - r.begin, chunk);
          for (int64_t i = r.begin; i < r.end; ++i) seen[size_t(i)]++;
        }
        for (int64_t i = 0; i < n; ++i)
          ASSERT_EQ(seen[size_t(i)], 1) << i << " of " << n << ", chunk " << chunk << ", " << threads << " threads";
      }
  set_thread_count(0);
}

// A thread done with its own segment takes chunks from the back of the
// slow one's: thread 0 keeps a prefix of its segment, the rest goes to
// thread 1 (from the front, the two would alternate).
TEST(Steal, TheFasterThreadTakesFromTheBack) {
  set_thread_count(2);
  g_steal_test_delay_us = 2000;  // thread 0: 2.5 ms an item, thread 1: 0.5 ms
  std::vector<int> by(64, -1);
  StealSegments steal(64, 1);
  ASSERT_EQ(steal.threads(), 2);
  int ran = 0;
#pragma omp parallel num_threads(steal.threads())
  {
#pragma omp single
    ran = omp_get_num_threads();
    for (StealRange r(steal); r.next();)
      for (int64_t i = r.begin; i < r.end; ++i) {
        std::this_thread::sleep_for(std::chrono::microseconds(500));
        by[size_t(i)] = omp_get_thread_num();
      }
  }
  g_steal_test_delay_us = 0;
  set_thread_count(0);
  if (ran < 2) GTEST_SKIP() << "one thread only";
  for (int i = 32; i < 64; ++i) EXPECT_EQ(by[size_t(i)], 1) << i;  // its own segment
  int first_taken = 32;
  while (first_taken > 0 && by[size_t(first_taken) - 1] == 1) --first_taken;
  EXPECT_LT(first_taken, 32) << "thread 1 took some of thread 0's";
  EXPECT_GT(first_taken, 0) << "thread 0 kept the front of its own";
  for (int i = 0; i < first_taken; ++i) EXPECT_EQ(by[size_t(i)], 0) << i;
}

// Whole frames with the 16-lane paths and without, at sizes smaller than,
// equal to and just past one vector, for every method and albedo source
// (gray clouds take eye-dome lighting): the same color, depth and mask.
TEST(Renderer, WidePathsGiveTheSameFrames) {
  if (!wide_simd_supported()) GTEST_SKIP() << "this CPU or build has no AVX-512 path";
  PointCloud c = random_cube(20000, -1, 1, 4, true);
  std::mt19937 rng(1);
  PointCloud colored = c, gray = c;
  for (size_t i = 0; i < c.size(); ++i) {
    colored.colors.push_back(uint32_t(rng()) & 0xffffffu);
    c.intensity.push_back(float(rng() % 500));
  }
  for (const PointCloud* cloud : {&c, &colored, &gray}) {
    Renderer r(*cloud);
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{1, 1}, {3, 2}, {15, 7}, {16, 16}, {17, 9}, {33, 40}, {100, 61}}) {
      const Camera cam = look_at({0.3, -2.5, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, w, h);
      for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
        SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + " " + method_name(m) +
                     (cloud->has_color() ? ", color" : cloud->has_intensity() ? ", intensity" : ", gray"));
        RenderOptions o;
        o.method = m;
        Frame a, b;
        {
          const WideSimd narrow(false);
          a = r.render(cam, o);
        }
        {
          const WideSimd wide(true);
          b = r.render(cam, o);
        }
        EXPECT_EQ(a.color.data, b.color.data);
        EXPECT_EQ(a.depth.data, b.depth.data);
        EXPECT_EQ(a.mask.data, b.mask.data);
      }
    }
  }
}

TEST(Renderer, RejectsBadOptions) {
  PointCloud c;
  c.positions = {{0, 0, 1}};
  Renderer r(c);
  const Camera cam = axis_camera(8, 8, 8);
  RenderOptions o;
  o.threshold = -1;
  EXPECT_THROW(r.render(cam, o), Error);
  o = RenderOptions{};
  o.method = Method::Fixed;
  o.param = 2.5;
  EXPECT_THROW(r.render(cam, o), Error);
  o = RenderOptions{};
  o.shade = ShadeMode::Color;  // no colors
  EXPECT_THROW(r.render(cam, o), Error);
  o = RenderOptions{};
  o.e = 0;
  EXPECT_THROW(r.render(cam, o), Error);
  o = RenderOptions{};
  o.fill.background_levels = -1;
  EXPECT_THROW(r.render(cam, o), Error);
  o = RenderOptions{};
  o.fill.background_sectors = 9;
  EXPECT_THROW(r.render(cam, o), Error);
}

TEST(Renderer, ReusesItsBuffersAcrossFrames) {
  const Camera cam = axis_camera(64, 64, 64);
  Planes pl = plane_behind_plane(cam, 3);
  Renderer r(pl.cloud);
  RenderOptions o;
  const Frame& f = r.render(cam, o);
  const void* p0 = r.points().key.data.data();
  const void* p1 = f.depth.data.data();
  const void* p2 = f.mask.data.data();
  const Frame copy = f;  // a copy owns its images
  r.render(axis_camera(64, 64, 80), o);
  EXPECT_EQ(p0, r.points().key.data.data());
  EXPECT_EQ(p1, f.depth.data.data());  // moved out and back, not reallocated
  EXPECT_EQ(p2, f.mask.data.data());
  EXPECT_NE(copy.depth.data, f.depth.data);  // the copy kept the first view
  // The stage outputs moved into the frame leave nothing behind.
  EXPECT_TRUE(r.filled().depth.data.empty());
  EXPECT_TRUE(r.points().depth.data.empty());
  EXPECT_TRUE(r.occlusion().code.data.empty());
}

// The memory target (issue: speed on the CPU): at 1024x1024 with two
// threads, everything the renderer holds for its frames stays within
// 64 MiB, whichever method ran last (the buffers of all of them are kept).
TEST(Renderer, FrameStateFitsIn64MiB) {
  ScanOptions so;
  so.points = 200'000;
  const PointCloud cloud = scan_scene(make_indoor_scene(), so);
  Renderer r(cloud);
  set_thread_count(2);
  for (Method m : {Method::None, Method::Fixed, Method::Depth, Method::Density}) {
    RenderOptions o;
    o.method = m;
    r.render(demo_view('A', 1024, 1024), o);
  }
  RenderOptions edl;  // eye-dome lighting's log depths too
  edl.shade = ShadeMode::Edl;
  edl.shading.edl_radius = 8;
  r.render(demo_view('A', 1024, 1024), edl);
  set_thread_count(0);
  const double mib = double(r.memory_bytes()) / (1 << 20);
  EXPECT_LE(mib, 64.0);
  EXPECT_GT(mib, 40.0);  // it counts the frame buffers at all
}

// Without eye-dome lighting the renderer shades each row as it fills it:
// the stats say so, and the filled weight and color images (16 bytes a
// pixel) are neither kept nor counted; with lighting, both stages as before.
TEST(Renderer, ShadesInTheFillWithoutLighting) {
  const Camera cam = axis_camera(96, 64, 64);
  Planes pl = plane_behind_plane(cam, 3);
  std::mt19937 rng(5);
  for (size_t i = 0; i < pl.cloud.size(); ++i) pl.cloud.colors.push_back(uint32_t(rng()) & 0xffffffu);
  Renderer r(pl.cloud);
  RenderOptions lit;
  lit.shade = ShadeMode::Edl;
  r.render(cam, lit);
  EXPECT_FALSE(r.stats().shaded_in_fill);
  EXPECT_GT(r.stats().ms_shade, 0.0);  // the lighting's pass timed on its own, not inside ms_fill
  EXPECT_EQ(r.filled().weight.size(), size_t(96 * 64));
  EXPECT_EQ(r.filled().color.size(), size_t(96 * 64));
  const size_t with_images = r.memory_bytes();
  const Frame plain = r.render(cam, RenderOptions{});  // colors: no lighting
  EXPECT_TRUE(r.stats().shaded_in_fill);
  EXPECT_EQ(r.stats().ms_shade, 0.0);
  EXPECT_GT(r.stats().ms_fill, 0.0);
  EXPECT_TRUE(r.filled().weight.data.empty());
  EXPECT_TRUE(r.filled().color.data.empty());
  // (less the row of each thread, 16 bytes a pixel too: at most 8 here)
  EXPECT_LE(r.memory_bytes() + size_t(96 * (64 - 8) * 16), with_images);
  // The frame is fill() then shade() on the renderer's point image (whose
  // keys carried the colors) and mask.
  PointImage p;
  p.depth = plain.point_depth;
  p.index = r.points().index;
  p.payload = r.points().payload;
  EXPECT_EQ(p.payload, Payload::Color);
  OcclusionMask m;
  m.code = plain.mask;
  PixelAlbedo words;
  pixel_albedo(pl.cloud, p, AlbedoSource::Color, 0, 1, words);
  EXPECT_EQ(words.word.data, p.index.data);
  FillScratch scratch;
  FilledImage f;
  fill(p, m, words, RenderOptions{}.fill, scratch, f);
  Image<Rgb8> color;
  shade(f, ShadeOptions{}, color);
  EXPECT_EQ(color.data, plain.color.data);
  EXPECT_EQ(f.depth.data, plain.depth.data);
}

// Without RenderOptions::fill.depth the frame has no filled depth (and the
// renderer holds 4 bytes a pixel less); its colors, mask and point depths
// are the same, for the method without a test (the fill from the point
// image) and with one (from the pyramid's level 0). Eye-dome lighting
// reads the filled depths: with it they are in the frame anyway.
TEST(Renderer, LeavesOutTheFilledDepthWhenAsked) {
  const Camera cam = axis_camera(96, 64, 64);
  Planes pl = plane_behind_plane(cam, 3);
  std::mt19937 rng(6);
  for (size_t i = 0; i < pl.cloud.size(); ++i) pl.cloud.colors.push_back(uint32_t(rng()) & 0xffffffu);
  for (Method m : {Method::None, Method::Density}) {
    for (ShadeMode shade : {ShadeMode::Auto, ShadeMode::Edl}) {
      SCOPED_TRACE(std::string(method_name(m)) + (shade == ShadeMode::Edl ? ", lighting" : ""));
      Renderer r(pl.cloud);
      RenderOptions o;
      o.method = m;
      o.shade = shade;
      const Frame with = r.render(cam, o);
      EXPECT_TRUE(r.stats().filled_depth);
      ASSERT_EQ(with.depth.size(), size_t(96 * 64));
      const size_t held = r.memory_bytes();
      o.fill.depth = false;
      const Frame& without = r.render(cam, o);
      EXPECT_EQ(without.color.data, with.color.data);
      EXPECT_EQ(without.mask.data, with.mask.data);
      EXPECT_TRUE(same_bits(without.point_depth.data, with.point_depth.data));
      if (shade == ShadeMode::Edl) {
        EXPECT_TRUE(r.stats().filled_depth);
        EXPECT_TRUE(same_bits(without.depth.data, with.depth.data));
      } else {
        EXPECT_FALSE(r.stats().filled_depth);
        EXPECT_TRUE(without.depth.data.empty());
        EXPECT_LE(r.memory_bytes() + size_t(96 * 64 * 4), held);
      }
      if (m == Method::Density) {
        EXPECT_GT(r.stats().removed, 0u);
      }
    }
  }
}

// The winners are kept when asked for; otherwise a colored cloud's keys
// carry the colors and read_winners says what to do. Without ties (random
// points) both give the same frame.
TEST(Renderer, KeepsTheWinnersWhenAsked) {
  PointCloud c = random_cube(20000, -1, 1, 8, true);
  std::mt19937 rng(9);
  for (size_t i = 0; i < c.size(); ++i) {
    c.colors.push_back(uint32_t(rng()) & 0xffffffu);
    c.intensity.push_back(float(rng() % 100));
  }
  const Camera cam = look_at({0.3, -2.5, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, 80, 60);
  Renderer r(c);
  RenderOptions o;
  const Frame carried = r.render(cam, o);
  EXPECT_EQ(r.points().payload, Payload::Color);
  Image<uint32_t> w;
  try {
    r.read_winners(w);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("RenderOptions::winners"), std::string::npos) << e.what();
  }
  // Intensity from a point image that holds colors cannot be looked up.
  PixelAlbedo words;
  EXPECT_THROW(pixel_albedo(c, r.points(), AlbedoSource::Intensity, 0, 1, words), Error);
  o.winners = true;
  const Frame kept = r.render(cam, o);
  EXPECT_EQ(r.points().payload, Payload::Index);
  r.read_winners(w);
  size_t points = 0;
  for (size_t i = 0; i < w.size(); ++i) {
    if (w.data[i] == kNoPoint) continue;
    ++points;
    ASSERT_LT(w.data[i], c.size());
    ASSERT_EQ(carried.point_depth.data[i], kept.point_depth.data[i]);
  }
  EXPECT_GT(points, size_t(1000));
  EXPECT_EQ(carried.color.data, kept.color.data);
  EXPECT_EQ(carried.depth.data, kept.depth.data);
  EXPECT_EQ(carried.mask.data, kept.mask.data);
  // Shaded by intensity, the keys carry the intensities, and the frame is
  // the same again.
  o.shade = ShadeMode::Intensity;
  const Frame by_index = r.render(cam, o);
  o.winners = false;
  const Frame by_intensity = r.render(cam, o);
  EXPECT_EQ(r.points().payload, Payload::Intensity);
  EXPECT_THROW(r.read_winners(w), Error);
  EXPECT_THROW(pixel_albedo(c, r.points(), AlbedoSource::Color, 0, 1, words), Error);
  EXPECT_EQ(by_intensity.color.data, by_index.color.data);
  EXPECT_EQ(by_intensity.depth.data, by_index.depth.data);
  // Gray (eye-dome lighting on no albedo): the indices.
  PointCloud gray = c;
  gray.colors.clear();
  gray.intensity.clear();
  Renderer rg(gray);
  o.shade = ShadeMode::Auto;
  rg.render(cam, o);
  EXPECT_EQ(rg.points().payload, Payload::Index);
  rg.read_winners(w);
}

// ---- point order and batches

TEST(PointOrder, MortonIsAPermutationThatGroupsNeighbours) {
  // An 8x8x8 grid in scan order: after sorting, the first 8 points are one
  // 2x2x2 block (the curve's first cell), and colors travel with points.
  PointCloud c;
  for (int z = 0; z < 8; ++z)
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) {
        c.positions.push_back({float(x), float(y), float(z)});
        c.colors.push_back(pack_rgb(uint32_t(x), uint32_t(y), uint32_t(z)));
      }
  const PointCloud before = c;
  const std::vector<uint32_t> order = sort_morton(c);
  ASSERT_EQ(order.size(), 512u);
  std::vector<uint32_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  for (uint32_t i = 0; i < 512; ++i) ASSERT_EQ(sorted[i], i) << "a permutation";
  for (size_t i = 0; i < 512; ++i) {
    ASSERT_EQ(c.positions[i].x, before.positions[order[i]].x);
    ASSERT_EQ(c.colors[i], before.colors[order[i]]);
  }
  for (size_t i = 0; i < 8; ++i) {
    EXPECT_LE(c.positions[i].x, 1.0f);
    EXPECT_LE(c.positions[i].y, 1.0f);
    EXPECT_LE(c.positions[i].z, 1.0f);
  }
}

// Morton order checked without its bit interleaving (Chan's comparison: the
// axis whose coordinates differ in the highest bit decides, z over y over x
// at the same bit, as the keys interleave them x, y, z from the bottom).
bool morton_less(const std::array<uint32_t, 3>& a, const std::array<uint32_t, 3>& b) {
  auto below = [](uint32_t u, uint32_t v) { return u < v && u < (u ^ v); };  // msb(u) < msb(v)
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (!below(a[size_t(k)] ^ b[size_t(k)], a[size_t(axis)] ^ b[size_t(axis)])) axis = k;
  return a[size_t(axis)] < b[size_t(axis)];
}

TEST(PointOrder, MortonSortIsTheCurvesOrderWithTiesByIndex) {
  // Integer coordinates over 0 .. 2^21 - 1 on the longest axis: the curve's
  // cells are then the coordinates themselves. Points near and very near
  // each other, whose codes share their top bits (sort_morton sorts by those
  // first, then puts such runs in order), and a fifth of the points repeat
  // earlier ones (equal codes), so that the order of equal codes shows.
  constexpr size_t kPoints = 50000;
  const uint32_t last = (1u << 21) - 1;
  std::mt19937 rng(5);
  PointCloud c;
  auto add = [&](uint32_t x, uint32_t y, uint32_t z) {
    c.positions.push_back({float(x), float(y), float(z)});
    c.colors.push_back(uint32_t(c.positions.size()));  // the original index, to follow
  };
  add(0, 0, 0);
  add(last, 5, 9);
  while (c.size() < kPoints) {
    if (rng() % 5 == 0) {
      const Vec3f p = c.positions[rng() % c.positions.size()];
      add(uint32_t(p.x), uint32_t(p.y), uint32_t(p.z));
      continue;
    }
    const int r = int(rng() % 4);
    const uint32_t span = r == 0 ? last + 1 : r == 1 ? 4096u : 16u;  // far, near and very near
    add(uint32_t(rng() % span), uint32_t(rng() % span) / 2, uint32_t(rng() % span) / 3);
  }
  std::vector<std::vector<uint32_t>> orders;
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    PointCloud d = c;
    orders.push_back(sort_morton(d));
    const std::vector<uint32_t>& order = orders.back();
    ASSERT_EQ(order.size(), c.size());
    for (size_t i = 0; i < order.size(); ++i) ASSERT_EQ(d.colors[i], c.colors[order[i]]);
    for (size_t i = 1; i < order.size(); ++i) {
      const Vec3f p = d.positions[i - 1], q = d.positions[i];
      const std::array<uint32_t, 3> a{uint32_t(p.x), uint32_t(p.y), uint32_t(p.z)}, b{uint32_t(q.x), uint32_t(q.y), uint32_t(q.z)};
      ASSERT_FALSE(morton_less(b, a)) << "position " << i;
      if (a == b) {
        ASSERT_LT(order[i - 1], order[i]) << "equal keys keep their index order, position " << i;
      }
    }
  }
  set_thread_count(0);
  EXPECT_EQ(orders[0], orders[1]);
}

TEST(PointOrder, MortonSortLeavesNonFinitePointsOutOfTheBounds) {
  // Points with a NaN or infinite coordinate do not move the bounds, so the
  // finite points keep the order they have without them.
  PointCloud finite = random_cube(5000, -2, 2, 3, false);
  PointCloud mixed = finite;
  const float bad[] = {NAN, INFINITY, -INFINITY};
  for (int i = 0; i < 300; ++i) {
    Vec3f p{0.5f, -0.25f, 1.0f};
    (i % 3 == 0 ? p.x : i % 3 == 1 ? p.y : p.z) = bad[i % 3 == 2 ? 0 : (i / 3) % 3];
    mixed.positions.push_back(p);
  }
  const std::vector<uint32_t> alone = sort_morton(finite), with = sort_morton(mixed);
  std::vector<uint32_t> finite_part;
  for (uint32_t i : with)
    if (i < alone.size()) finite_part.push_back(i);
  EXPECT_EQ(finite_part, alone);
  std::vector<uint32_t> sorted = with;
  std::sort(sorted.begin(), sorted.end());
  for (uint32_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i) << "a permutation";
  // A cloud with no finite coordinate at all.
  PointCloud none;
  for (int i = 0; i < 10; ++i) none.positions.push_back({NAN, INFINITY, -INFINITY});
  EXPECT_EQ(sort_morton(none).size(), 10u);
  // Colors that do not match the positions: refused, not read past.
  PointCloud torn = random_cube(100, 0, 1, 4, false);
  torn.colors.assign(99, 0);
  try {
    sort_morton(torn);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Internal);
  }
}

TEST(PointOrder, BatchesBoundTheirPointsAndCullingChangesNothing) {
  const PointCloud c = random_cube(50000, -3, 3, 5, true);
  const PointBatches b = make_batches(c, 1000);
  ASSERT_EQ(b.bounds.size(), 50u);
  for (size_t i = 0; i < c.size(); ++i) {
    const auto& bb = b.bounds[i / 1000];
    ASSERT_TRUE(c.positions[i].x >= bb[0] && c.positions[i].x <= bb[3]) << i;
    ASSERT_TRUE(c.positions[i].z >= bb[2] && c.positions[i].z <= bb[5]) << i;
  }
  // Half the cloud is behind this camera: whole batches are culled, and the
  // result is the same as without batches.
  const Camera cam = axis_camera(64, 48, 40);
  PointImage a, d;
  ProjectStats sa, sd;
  project(c, cam, a, &sa, &b);
  project(c, cam, d, &sd);
  EXPECT_EQ(keys_of(a), keys_of(d));
  EXPECT_EQ(sa.culled, sd.culled);
  EXPECT_GT(sa.culled, c.size() / 2);
}
