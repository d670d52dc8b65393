// The stages of the ssvis pipeline, each a function from its input types to
// its own output type, so the compiler enforces their order:
//
//   project   PointCloud + Camera        -> PointImage
//   pyramid   PointImage                 -> DepthPyramid
//   levels    PointImage / DepthPyramid  -> LevelMap     (fixed, depth, density)
//   occlusion DepthPyramid + LevelMap    -> OcclusionMask
//   fill      PointImage / DepthPyramid + OcclusionMask -> FilledImage
//   shade     FilledImage                -> Image<Rgb8>
//
// Renderer (render.hpp) calls them in that order; without eye-dome
// lighting it runs fill and shade as one pass over the rows
// (fill_and_shade), which keeps the filled color and weight a row at a
// time. Outputs are passed by reference and reuse their storage across
// frames: no stage allocates once the image size is stable. Every stage
// gives the same result for any number of threads.
#pragma once
#include <array>
#include <bit>
#include <cstdint>
#include <limits>
#include <vector>

#include "ssvis/camera.hpp"
#include "ssvis/defaults.hpp"
#include "ssvis/cloud.hpp"
#include "ssvis/image.hpp"

namespace ssvis {

// ---- SIMD width (src/cpu/simd.cpp) -----------------------------------------

// In a build with AVX2, the density grid, the occlusion test, the fill's
// albedo gather, level-1 pull and level-0 pass, and shading without
// lighting run 8 pixels at a time, or 16 in AVX-512 lanes where the CPU has
// AVX-512 F, BW, VL and DQ (detected at run time); the fill's higher pull
// and push levels 2 or 4 texels a register; the projection's first pass
// has a 16-lane path. A portable build goes pixel by pixel. Every width
// gives the same bits. wide_simd_supported() is false without such a
// CPU or with SSVIS_SIMD=avx2 in the environment; wide_simd() says whether
// the 16-lane paths run now; allow_wide_simd(false) keeps to the narrower
// ones (for tests and benchmarks; process-wide).
bool wide_simd_supported();
bool wide_simd();
void allow_wide_simd(bool allowed);
// "AVX-512" (the wide paths run), "AVX2" (a build for x86-64-v3) or
// "baseline" (a portable build): what `ssvis bench` reports.
const char* simd_name();

// ---- 1. project (src/cpu/project.cpp) --------------------------------------

constexpr uint32_t kNoPoint = 0xffffffffu;
// The bits of a packed color (pack_rgb) that a Payload::Color key carries.
constexpr uint32_t kColorBits = 0x00ffffffu;
// The one NaN a Payload::Intensity key carries for any NaN intensity (so
// that none reads as kNoPoint): what it carries for an intensity of these
// bits, and for v.
constexpr uint32_t kNaNBits = 0x7fc00000u;
inline uint32_t carried_intensity_bits(uint32_t bits) {
  return (bits & 0x7fffffffu) > 0x7f800000u ? kNaNBits : bits;
}
inline uint32_t intensity_bits(float v) { return carried_intensity_bits(std::bit_cast<uint32_t>(v)); }
constexpr int kProjectThreads = 256;  // most threads the projection uses

// One pixel per point: the nearest point wins, ties go to the lowest index
// (or the lowest color word or intensity's bits: Payload).

// What the projection's keys carry below the depth, and so what
// PointImage::index holds: each winner's index in the cloud, its packed
// color (the low 24 bits of PointCloud::colors), or the bits of its
// intensity (any NaN as kNaNBits). The color or intensity is what the fill
// needs from the winner: carried through the projection, which streams the
// points anyway, it saves the fill's gather of it from the cloud (a cache
// miss a pixel or so).
enum class Payload { Index, Color, Intensity };

// The words a payload carries, one a point: the cloud's colors (Color),
// its intensities' bits (Intensity), or none (Index: null).
inline const uint32_t* carried_words(const PointCloud& cloud, Payload payload) {
  return payload == Payload::Color       ? cloud.colors.data()
         : payload == Payload::Intensity ? reinterpret_cast<const uint32_t*>(cloud.intensity.data())
                                         : nullptr;
}

struct PointImage {
  // Scratch of the stage: (bits of the float depth) << 32 | payload, and
  // UINT64_MAX where no point. Positive floats order like their bits, so
  // the smallest key is the nearest point, then, at exactly the same depth,
  // the lowest index (Index), color word (Color) or intensity's bits
  // (Intensity). Holds a few slots per thread (up to kProjectThreads
  // threads) past the last row, where each thread's culled points go. All
  // UINT64_MAX after the stage (depth and index hold the result), and
  // keys_clear says so: the next frame then needs no clear. Whoever writes
  // to `key` between frames sets keys_clear to false.
  Image<uint64_t> key;
  bool keys_clear = false;
  // View-space z of the winning point, 0 where none. A point's is above 0:
  // the projection culls z <= near, and near is 0 or more (view_transform),
  // so depth > 0 says where a point is (the pyramid reads that alone).
  Image<float> depth;
  // Its index in the cloud (payload Index), color word (Color) or
  // intensity's bits (Intensity), which never equal kNoPoint; kNoPoint where
  // none.
  Image<uint32_t> index;
  Payload payload = Payload::Index;
  // Scratch: the batches and finer runs in view (first, end, rows they can
  // reach, whether wholly inside), the box tests' results per batch and
  // per finer run of a split batch (see project()); the points (each unit's spread over its rows) and their cost, cumulative
  // over the rows; each thread's band of rows; and each band's measured
  // time per point, relative to the frame's mean, which the next frame's
  // bands weigh the rows by (see project()).
  std::vector<std::array<int64_t, 5>> units, unit_slots;
  std::vector<std::array<int32_t, 3>> fine_rows;
  std::vector<double> row_points, row_cost;
  // Per row (and one past the last), the units that can reach it: no point
  // lands on a row with 0 (the resolve, the pyramid and the intensities'
  // gray words skip its reads). Empty where not made by project().
  std::vector<int> row_units;
  std::vector<int> band_rows;
  std::vector<double> band_rate;
  // The order in which the scatter takes each chunk's minima (the same
  // keys in any order): in the points' order, or round the chunk's four
  // quarters, so that points on one pixel, which follow one another where
  // a view holds many points a pixel, do not wait on each other's stores.
  // Auto: round the quarters after a frame that landed kDenseScatter or
  // more points a pixel that holds one (points_per_pixel), else in order.
  enum class ScatterOrder { Auto, InOrder, Quarters };
  ScatterOrder scatter_order = ScatterOrder::Auto;
  // The last frame's points landed per pixel that holds one (0 before a
  // first frame). (Its order: ProjectStats::scattered_by_quarters.)
  double points_per_pixel = 0;
  // Whether row y is known to hold no point (row_units 0); false where
  // row_units is not project()'s for this image.
  bool row_empty(int y) const {
    return row_units.size() == size_t(index.height) + 1 && row_units[size_t(y)] == 0;
  }
};

// Points landed a pixel from which the scatter goes round the quarters
// (PointImage::ScatterOrder::Auto): the 10M-point room seen whole (about
// 25 a pixel) projects 4-18% faster that way, its inside (about 3) 4-9%
// slower. (table_scene_lms400.pcd and the lion seen whole: 3.3 and 2.8.)
constexpr double kDenseScatter = 8;

struct ProjectStats {
  size_t points_in = 0;   // points in the cloud
  size_t culled = 0;      // behind the near plane, outside the image, or not finite
  size_t projected = 0;   // landed on a pixel (points_in - culled)
  size_t pixels = 0;      // pixels that hold a point
  // The scatter took its minima round its chunks' quarters
  // (PointImage::ScatterOrder), not in the points' order.
  bool scattered_by_quarters = false;
};

// Bounds of consecutive runs of `size` points (positions relative to the
// cloud's offset), so the projection can skip a run that lies wholly outside
// the view. Tight when the cloud is in a coherent order (sort_morton).
// 2048 by measurement: 10M points on the bench path project in 4.1 ms with
// runs of 4096, 3.8 with 2048 or 1024 (fewer points of runs that straddle
// the view's or a thread band's edge), 3.9 with 512 (more box tests).
constexpr size_t kDefaultBatch = 2048;
// Each run is also cut into kFineRuns finer runs with their own bounds, into
// which the projection splits a run that crosses the view's edge: the finer
// runs out of view are skipped, and those wholly inside need no per-point
// tests (8 by measurement: the projection 4-5% faster with 4, 2% with 16,
// 7-9% with 8).
constexpr size_t kFineRuns = 8;
// Consecutive runs are grouped kGroupRuns at a time under one box (their
// union), so that the box tests skip a group out of view with one test
// (group_in_view) and take a group wholly inside without its runs' own
// view tests.
constexpr size_t kGroupRuns = 16;
struct PointBatches {
  size_t size = kDefaultBatch;
  std::vector<std::array<float, 6>> bounds;  // min x y z, max x y z per run (of its finite points)
  std::vector<uint8_t> finite;               // 1 where every point of the run is finite
  size_t fine_size = 0;                      // points of a finer run: size / kFineRuns, rounded up
  std::vector<std::array<float, 6>> fine_bounds;  // kFineRuns per run (run b's from b * kFineRuns)
  std::vector<uint8_t> fine_finite;
  std::vector<std::array<float, 6>> group_bounds;  // the union of runs g kGroupRuns .. (g + 1) kGroupRuns - 1
  std::vector<uint8_t> group_finite;               // 1 where each of them is finite
};
// `fine`: the finer runs' bounds too (the CPU projection splits batches by
// them; without, it projects whole batches).
PointBatches make_batches(const PointCloud& cloud, size_t size = kDefaultBatch, bool fine = true);

// The camera folded with the cloud's offset (in double, then rounded to
// float): camera-space p = R x + t for a position x relative to the offset;
// pixel u = fx x / z + cx, v = fy y / z + cy. Both backends project with it.
// near is the camera's, or 0 where that is below 0 (the renderers refuse
// such a camera): every point projected has z > 0.
struct ViewTransform {
  float R[9], t[3];
  float fx, fy, cx, cy, near;
  float width, height;  // the image, pixels
};
ViewTransform view_transform(const PointCloud& cloud, const Camera& camera);

// False when the box (min x y z, max x y z, relative to the offset) lies
// wholly behind the near plane or beyond one side plane of the view.
bool box_in_view(const std::array<float, 6>& box, const ViewTransform& view);
// box_in_view for a box widened by 1e-4 x (1 + its largest coordinate + the
// view's largest translation), so that it is false only where box_in_view
// is false for every box within it, whatever the rounding of their
// corners; false for an empty box (min > max, as the bounds of a run with no
// finite point), true for one with an infinite coordinate.
bool group_in_view(const std::array<float, 6>& box, const ViewTransform& view);
// Rows lo..hi (inclusive, within 0..H-1) that points of the box can land
// on, conservatively; lo > hi when none can. The projection gives each
// thread the batches that reach its band of rows.
void box_rows(const std::array<float, 6>& box, const ViewTransform& view, int H, int& lo, int& hi);
// True when the box lies well inside the view: every corner at least twice
// the near distance (plus 1e-3) in front of the eye and 2 pixels inside
// every edge of the image. Every finite point of the box then lands on a
// pixel (the projection of a box in front of the eye is the convex hull of
// its corners'), so the projection needs no per-point tests for it.
bool box_inside(const std::array<float, 6>& box, const ViewTransform& view);

// `batches`, when given, must come from make_batches(cloud). Payload::Color
// and Payload::Intensity need a cloud with colors or intensities
// (Error(Usage) otherwise).
void project(const PointCloud& cloud, const Camera& camera, PointImage& out,
             ProjectStats* stats = nullptr, const PointBatches* batches = nullptr,
             Payload payload = Payload::Index);

// ---- 2. depth pyramid (src/cpu/pyramid.cpp) --------------------------------

// Level 0 is the point image; each texel of level k+1 keeps the child of its
// 2x2 block (of level k) with the smallest depth: conservative toward the
// front surface (Bouchiba et al. 2018). Level k has ceil(W / 2^k) columns.
// A texel records which level-0 pixel its point came from; the point's
// camera-space position (x right, y down, z forward) is rebuilt from that
// pixel's centre and the depth, within half a pixel of the point's own.
struct DepthPyramid {
  std::vector<Image<float>> z;       // depth; +infinity where the block is empty
  // Level-0 pixel of that point, y << 16 | x, for levels 1 and up; src[0]
  // is empty (a level-0 texel's source is itself: see source()).
  std::vector<Image<uint32_t>> src;
  // Camera-space x and y of that point, position_of(src, z), for levels 1
  // and up, so that the occlusion test reads them instead of rebuilding
  // them per neighbour (+-inf or NaN where the block is empty); point_x[0]
  // and point_y[0] are empty. derive_positions() sets them from src and z
  // (build_depth_pyramid does so itself).
  std::vector<Image<float>> point_x, point_y;
  float cx = 0, cy = 0, inv_fx = 1, inv_fy = 1;  // the camera's, to rebuild positions
  // Scratch (build_depth_pyramid): the level-0 rows before each row that a
  // unit of the projection reaches.
  std::vector<int> reached_before;
  int levels() const { return int(z.size()); }
  uint32_t source(int level, int x, int y) const {
    return level == 0 ? uint32_t(y) << 16 | uint32_t(x) : src[size_t(level)].at(x, y);
  }
  Vec3f position(int level, int x, int y) const {
    return position_of(source(level, x, y), z[size_t(level)].at(x, y));
  }
  Vec3f position_of(uint32_t source, float depth) const {
    // (x + 0.5 - cx) written as x - (cx - 0.5), as the occlusion loop does.
    return Vec3f{(float(source & 0xffffu) - (cx - 0.5f)) * inv_fx * depth,
                 (float(source >> 16) - (cy - 0.5f)) * inv_fy * depth, depth};
  }
  void derive_positions();
};

// Builds levels 0 .. levels-1 (levels >= 1) for the camera the points were
// projected with. Where `points.row_units` is project()'s (one count per
// row, and one past), a row it gives 0 holds no point: the texels over such
// rows only are written without reading the rows below (the same values).
void build_depth_pyramid(const PointImage& points, const Camera& camera, int levels,
                         DepthPyramid& out);

// ---- 3. neighbourhood level map (src/cpu/level_map.cpp) --------------------

// A neighbourhood of level l is the 3x3 block of cells of 2^l x 2^l pixels
// around the pixel's own cell: L = 3 * 2^l pixels wide. A rule gives the side
// L in pixels; the level is l = round(log2(L / 3)), clamped to
// [0, max_level]. (The papers write l = log2 L; the factor 3 and the rounding
// are absorbed by the parameters p and p'.)
struct LevelMap {
  Image<uint8_t> level;  // per pixel; 0 where no point (never tested)
  // Or, where cell > 0 (level_map_fixed, level_map_depth, and
  // level_map_density with DensityOptions::per_pixel false), per cell: a
  // pixel (x, y) with a point has level
  // cells.at(x / cell, y / cell), and `level` is empty. The occlusion test
  // reads either form; per_pixel_levels() gives the first from the second.
  // (The density rule fills `cells` in either form; they are read only
  // where cell > 0.)
  int cell = 0;
  Image<uint8_t> cells;
};
// The per-pixel form of `levels` for the pixels with a point in `pyramid`
// (level 0 finite): `levels.level` itself when it has that form.
Image<uint8_t> per_pixel_levels(const LevelMap& levels, const DepthPyramid& pyramid);

// Level l >= j exactly when side_px >= 3 x 2^(j - 1/2) (in double), which
// is l = round(log2(side_px / 3)) written without log2, so that it is
// monotone by construction; NaN gives 0.
int level_from_side(double side_px, int max_level);

// The same rules as thresholds on the float each rule starts from, for
// backends that compare instead of taking logarithms: bound[j - 1] is the
// largest float z (depth rule, side = p / double(z)) or sigma (density
// rule, side = p / sqrt(double(sigma))) whose level is at least j, for
// j = 1..max_level; 0 when none is. The level of a positive z is then the
// count of j with z <= bound[j - 1], identical to level_from_side.
constexpr int kMaxLevels = 12;
std::array<float, kMaxLevels> depth_level_bounds(double p, int max_level);
std::array<float, kMaxLevels> density_level_bounds(double p, int max_level);

// Fixed (Pintus et al. 2011): the same level everywhere (per cell: cells of
// 16 pixels, every one `level`).
void level_map_fixed(const PointImage& points, int level, LevelMap& out);

// Depth-based (Bouchiba et al. 2018): L = p / z, z the smoothed depth: the
// nearest depth of the pixel's 8x8 block (pyramid level 3, or the top level
// when the pyramid is lower). p in pixels x scene units. Per cell: a cell
// is that level's texel (8 pixels a side, or 2^top), its level the rule's
// for the texel's depth (0 for an empty one). The pyramid must be the
// point image's (Error(Usage) otherwise).
void level_map_depth(const PointImage& points, const DepthPyramid& pyramid, double p,
                     int max_level, LevelMap& out);

// Density-based (Morishima & Ogawa): the image is cut into cells of
// `cell` x `cell` pixels (the paper: 16). In each cell, zmin is the nearest
// depth and the front points are those with z - zmin < e (scene units).
// sigma = front points / cell area (points per pixel), L = p' / sqrt(sigma),
// so that a neighbourhood holds about C = p'^2 front points. The level grid
// is then median filtered over 3x3 cells (levels jump up at object borders).
// Cells with no point have no level; the median takes only the cells that
// have one (the middle one of an even count is the lower). Partial cells at
// the right and bottom edges use their real area.
struct DensityOptions {
  double p = kDefaultDensityP;  // p' (dimensionless: sqrt of front points per neighbourhood)
  double e = kDefaultFrontE;    // front-point threshold, scene units
  // When > 0, the threshold scales with the cell instead: e = e_cells x the
  // width of one cell at the cell's zmin (zmin x cell / focal), the depth
  // range a 45-degree surface spans across the cell. Needs `focal`. 0 here
  // (the paper's fixed e); the Renderer passes RenderOptions::e_cells, whose
  // default is kDefaultFrontECells.
  double e_cells = 0;
  double focal = 0;             // pixels (fx), for e_cells
  int cell = 16;         // cell side, pixels
  bool median = true;    // 3x3 median over the cell levels
  int max_level = 7;
  // false: the LevelMap in its per-cell form (the renderer's: the occlusion
  // test expands each row's cells as it reads them, and no pass writes a
  // level per pixel).
  bool per_pixel = true;
};

struct DensityGrid {
  int cell = 16;
  Image<float> zmin;             // nearest depth in the cell; +inf when empty
  Image<uint32_t> front_count;   // points with z - zmin < e
  Image<float> sigma;            // front_count / cell area
  Image<int8_t> raw_level;       // level before the median; -1 when empty
  Image<int8_t> cell_level;      // level after the median; -1 when empty
};

// From the pyramid's level 0 (the point image's depths, +inf where no
// point: one word a pixel to read instead of the index and the depth).
void level_map_density(const DepthPyramid& pyramid, const DensityOptions& options,
                       DensityGrid& grid, LevelMap& out);

// 3x3 median over a grid of levels, ignoring cells at -1 (exposed for tests).
void median_filter_levels(const Image<int8_t>& in, Image<int8_t>& out);

// ---- 4. occlusion (src/cpu/occlusion.cpp) ----------------------------------

// Mask codes, as written by `ssvis render --mask`.
enum MaskCode : uint8_t { kMaskEmpty = 0, kMaskRemoved = 128, kMaskKept = 255 };

struct OcclusionMask {
  Image<uint8_t> code;  // MaskCode per pixel
  size_t removed = 0;
  size_t kept = 0;
  // Whether the vector kernels set their estimates aside and tested every
  // pixel one by one (the same verdicts, slower): for a scene so small or so
  // large, or a principal point so far off, that a neighbour's squared
  // distance could leave [2^-124, 2^124] (see src/cpu/occlusion_row.inl).
  bool one_by_one = false;
  // The pixels the vector kernels tested again one by one: those whose
  // estimated sum lay near the threshold, or every tested pixel with
  // one_by_one (0 for the per-pixel test of a build without AVX2).
  size_t tested_again = 0;
  // Scratch: a row of levels per thread, for a LevelMap in its per-cell form.
  std::vector<uint8_t> row_levels;
  // Scratch: each column's (c - pcx) / fx, the factor of a level-0 point's
  // x (DepthPyramid::position_of), for the vector kernels (from c = -1).
  std::vector<float> columns;
};

// The pyramidal 8-sector horizon test (Bouchiba et al. 2018, after Pintus et
// al. 2011). For pixel i with camera-space point x and level l[i]: on each
// pyramid level k = 0..l[i], the 8 cells around x's cell are the 8 sectors;
// for a cell's point y, openness = 1 - dot(normalize(y - x), normalize(-x))
// (the eye is the origin). Each sector keeps its smallest openness, starting
// at 1 (an empty sector is open; a point behind x cannot close it). The point
// is occluded when the mean over the 8 sectors is below `threshold`.
// Background pixels are not tested.
//
// In floats, as every path and backend computes it (no contraction, so the
// same bits): x = position(0, ...), e = -x / |x|, and for a cell's point y =
// position(k, ...) (DepthPyramid), d = y - x, |d|^2 = (d.x d.x + d.y d.y) +
// d.z d.z, d.e likewise, openness = 1 - d.e / sqrt(|d|^2); an empty cell
// (+inf) or |d|^2 = 0 (the same point) leaves the sector as it is. (The
// AVX2 and AVX-512 kernels estimate each cosine, with a fused d.e and an
// approximate reciprocal square root, and test again, in these operations,
// every pixel whose estimated sum lies near the threshold: the same
// verdicts.) A pyramid of no level or of more than 32 is an Error (usage),
// as is a level map that does not cover the image.
void estimate_occlusion(const DepthPyramid& pyramid, const LevelMap& levels,
                        double threshold, OcclusionMask& out);

// Marks every point kept (method `none`).
void keep_all(const PointImage& points, OcclusionMask& out);

// ---- 5. fill (src/cpu/fill.cpp) --------------------------------------------

// Pull-push interpolation (Gortler et al. 1996; Marroquim et al. 2007) of
// depth and color from the kept pixels, confidence weighted. Pull: each
// coarser texel averages its 2x2 children by weight, weight = min(1, sum).
// Push: from the top down, v = w v + (1 - w) up(v'), where up() is the
// bilinear (9/3/3/1) blend of the 4 nearest parents by weight; the final
// weight is w + (1 - w) up(w'). A pixel whose final weight is 0 (no kept
// point within about 2^levels pixels) is unfilled.
//
// Background test: a pixel with no point at all is filled only when points
// surround it: on each pull level k = 0..levels, the 8 cells around
// the pixel's cell are 8 sectors, and a sector is closed when one of its
// cells on some level up to `background_levels` holds a projected point
// (kept or removed: either shows a surface that way). With fewer than
// `background_sectors` of 8 closed (sectors that leave the image are not
// counted, and the share is kept) the pixel is background (unfilled), so
// the fill does not smear objects over an empty background. Removed
// (occluded) pixels are always filled.
struct FillOptions {
  int levels = 8;              // pull-push levels above the image; larger fills larger holes
  int background_sectors = 7;  // 1..8 closed sectors make an empty pixel a hole; 0 fills all
  int background_levels = 4;   // levels the background test looks at (3 * 2^4 = 48 px)
  // false: in a sparse image (fewer than half the pixels with a point:
  // around a scan most of the image is background) the push computes only
  // the texels whose value a filled pixel may read, and leaves the others
  // in FillScratch as pulled; true: every texel. The outputs are the same
  // (tested); true is for tests.
  bool push_every_texel = false;
  // false: FilledImage::depth is not written and is left empty (its
  // storage released), for a frame whose filled depths nobody reads (the
  // Renderer's fill -8% at 1024x1024: a store of 4 bytes a pixel saved);
  // the weight and color are the same. fill_and_shade with eye-dome
  // lighting, which reads them, writes them anyway.
  bool depth = true;
};

struct FilledImage {
  Image<float> depth;   // filled view-space z; 0 where unfilled (empty without FillOptions::depth)
  Image<float> weight;  // final confidence in [0, 1]; 0 where unfilled
  Image<Vec3f> color;   // filled albedo, 0..1 per channel
};

struct FillScratch {
  // Per level from 1 (level 0, the image, is never stored: see fill.cpp).
  std::vector<Image<float>> w;
  std::vector<Image<std::array<float, 4>>> v;     // r, g, b, z
  std::vector<Image<uint8_t>> occupied;           // any projected point, per level from 1 (0: the mask)
  std::vector<Image<uint8_t>> neighbours;         // per level: bit d = neighbour d occupied
  Image<uint8_t> background;                      // 1 where an empty pixel is background
  // Sparse images only (see push_every_texel). Level 1: 1 where a cell
  // holds a projected point or has one among its neighbours up to the
  // background test's top level (else its pixels are all background);
  // open_rows: 1 for a row with a cell that is not.
  Image<uint8_t> near1;
  std::vector<uint8_t> open_rows;
  // Per level from 1: nonzero where the push's value may be read (a pixel
  // that is filled reads it, or a texel below that is read); the push
  // leaves the others as pulled. `read_blocks`: a level's 2 x 2 blocks' OR.
  std::vector<Image<uint8_t>> read;
  Image<uint8_t> read_blocks;
  // fill_and_shade's rows of the filled weight and color, one per thread.
  Image<float> rows_weight;
  Image<Vec3f> rows_color;
};

// `albedo` holds the 0..1 RGB color of each pixel's point (see
// pixel_albedo()); only pixels coded kMaskKept in `mask` are sources. This
// overload goes pixel by pixel and texel by texel in every build (the
// reference the vector paths are tested against); the one taking a
// PixelAlbedo below gives the same bits with them.
void fill(const PointImage& points, const OcclusionMask& mask, const Image<Vec3f>& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out);

// Per-pixel albedo of the point image: the point's color, else its intensity
// as gray mapped from [intensity_min, intensity_max] to [0, 1] (clamped; the
// Renderer uses the cloud's 1st and 99th percentiles), else a light gray
// (0.8), depending on `source`.
enum class AlbedoSource { Color, Intensity, Gray };
void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float intensity_min, float intensity_max, Image<Vec3f>& out);

// The same albedo in one word a pixel (4 bytes instead of 12; what the
// Renderer uses): the point's packed color (Color), the bits of its gray
// value (Intensity), or none at all (Gray: 0.8; `word` is left as it was).
// Decoded to exactly pixel_albedo's floats. The words of pixels without a
// point are unspecified (the fill never reads them). From a point image with
// Payload::Color the words are its colors, and from one with
// Payload::Intensity its intensities mapped; the source must be the one the
// image holds, or Gray (Error(Usage) otherwise).
struct PixelAlbedo {
  AlbedoSource source = AlbedoSource::Gray;
  Image<uint32_t> word;
};
void pixel_albedo(const PointCloud& cloud, const PointImage& points, AlbedoSource source,
                  float intensity_min, float intensity_max, PixelAlbedo& out);
inline Vec3f decode_color(uint32_t c) {
  return Vec3f{red(c) / 255.0f, green(c) / 255.0f, blue(c) / 255.0f};
}
inline Vec3f decode_gray(uint32_t bits) {
  const float g = std::bit_cast<float>(bits);
  return Vec3f{g, g, g};
}
void fill(const PointImage& points, const OcclusionMask& mask, const PixelAlbedo& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out);
// From the point image the fill reads only the kept pixels' depths, and
// those equal the depth pyramid's level 0 there (build_depth_pyramid): these
// overloads read that instead (the same bits out), which the occlusion test
// has just read, so that the frame's last stages touch one copy of the
// depths, not two (the Renderer's fill -4..-8% in bench/ab/run). Level 0
// must be the mask's size (Error(Usage) otherwise).
void fill(const DepthPyramid& pyramid, const OcclusionMask& mask, const PixelAlbedo& albedo,
          const FillOptions& options, FillScratch& scratch, FilledImage& out);

// ---- 6. shade (src/cpu/shade.cpp) -------------------------------------------

// Eye-dome lighting (Boucheny 2009): for each filled pixel, the sum over its
// 8 neighbours at `radius` pixels of max(0, log2 z - log2 z_n) (unfilled
// neighbours count as far), and shade = exp(-strength * sum / 8), with
// log2 and exp as edl_log2 and edl_shadow below.
struct ShadeOptions {
  bool edl = false;
  double edl_strength = 80.0;
  int edl_radius = 1;     // pixels
  Rgb8 background{0, 0, 0};
};

// The lighting's two functions, written with + - * / and bit operations
// only, so that the per-pixel code and the vector kernels (which do the same
// operations lane by lane) give the same bits, where std::log2 and std::exp
// have no vector form that does. edl_log2(z): log2 z for z > 0, within 2e-7
// x max(1, |log2 z|) (z below FLT_MIN counts as FLT_MIN). edl_shadow(sum,
// strength): exp(-strength * sum / 8) for sum >= 0, within 4e-7 x max(1,
// strength * sum / 8) relative (the float rounding of the exponent); 1 for
// sum <= 0, about 2^-125 at the least.
float edl_log2(float z);
float edl_shadow(float sum, float strength);

// color = background * (1 - weight) + albedo * weight * edl factor.
// `log_depth` is scratch reused across frames (a ring of 2 r + 1 rows per
// thread, not an image).
void shade(const FilledImage& filled, const ShadeOptions& options, Image<float>& log_depth,
           Image<Rgb8>& out);
// The same with a scratch of its own (allocates).
void shade(const FilledImage& filled, const ShadeOptions& options, Image<Rgb8>& out);

// Stages 5 and 6 in one pass over the rows where the shading needs no
// neighbours (shading.edl false): each vector of pixels is shaded as soon as
// it is filled (pixels filled one by one go through a row of the thread's
// own, scratch.rows_*), so the filled weight and color (16 bytes a pixel)
// are never written out and read back. `color` gets the bytes shade()
// writes from fill()'s output, out.depth is fill()'s, and out.weight and
// out.color are left empty (their storage released). With eye-dome
// lighting, fill() then shade().
void fill_and_shade(const PointImage& points, const OcclusionMask& mask, const PixelAlbedo& albedo,
                    const FillOptions& fill_options, const ShadeOptions& shading, FillScratch& scratch,
                    Image<float>& log_depth, FilledImage& out, Image<Rgb8>& color);
// The same, the kept pixels' depths read from the pyramid's level 0 (see
// fill above).
void fill_and_shade(const DepthPyramid& pyramid, const OcclusionMask& mask, const PixelAlbedo& albedo,
                    const FillOptions& fill_options, const ShadeOptions& shading, FillScratch& scratch,
                    Image<float>& log_depth, FilledImage& out, Image<Rgb8>& color);

}  // namespace ssvis
