// The large buffers' pages: images allocated in 2 MiB pages, the points
// moved into them on request, nothing else changed.
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>
#include <string>

#include "helpers.hpp"
#include "ssvis/image.hpp"
#include "ssvis/io.hpp"
#include "ssvis/render.hpp"

namespace ssvis {
namespace {

constexpr uintptr_t kHugePage = uintptr_t(1) << 21;

// The system's transparent huge page mode ("always", "madvise", "never"),
// or "" where it cannot be read.
std::string thp_mode() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string line;
  if (!std::getline(in, line)) return "";
  const size_t a = line.find('['), b = line.find(']');
  return a == std::string::npos || b == std::string::npos ? "" : line.substr(a + 1, b - a - 1);
}

// AnonHugePages (KiB) of the mapping that holds p, from /proc/self/smaps;
// -1 where it cannot be read.
long smaps_huge_kib(const void* p) {
  std::ifstream in("/proc/self/smaps");
  if (!in) return -1;
  const uintptr_t a = uintptr_t(p);
  std::string line;
  bool inside = false;
  while (std::getline(in, line)) {
    uintptr_t lo = 0, hi = 0;
    char dash = 0;
    std::istringstream s(line);
    if (s >> std::hex >> lo >> dash >> hi && dash == '-' && line.find(':') > line.find(' ')) {
      inside = lo <= a && a < hi;
      continue;
    }
    if (inside && line.rfind("AnonHugePages:", 0) == 0) return std::stol(line.substr(14));
  }
  return -1;
}

// Free blocks of 2 MiB or more (order 9 and up of 4 KiB pages) in all
// zones, from /proc/buddyinfo; -1 where it cannot be read.
long free_huge_blocks() {
  std::ifstream in("/proc/buddyinfo");
  if (!in) return -1;
  long blocks = 0;
  std::string line;
  while (std::getline(in, line)) {
    // "Node 0, zone   Normal  c0 c1 ... c10": the counts after the zone's name.
    const size_t zone_at = line.find("zone");
    if (zone_at == std::string::npos) continue;
    std::istringstream s(line.substr(zone_at + 4));
    std::string zone;
    s >> zone;
    long count = 0;
    for (int order = 0; s >> count; ++order)
      if (order >= 9) blocks += count;
  }
  return blocks;
}

// The huge-page KiB under an image's pixels at p, or -1 with `why` where
// that cannot be checked here (ASan keeps images on the heap; THP off;
// smaps unreadable).
long huge_kib_under_image(const void* p, std::string& why) {
#if defined(__SANITIZE_ADDRESS__)
  (void)p;
  why = "under ASan big images stay on the heap";
  return -1;
#else
  const std::string mode = thp_mode();
  if (mode != "always" && mode != "madvise") {
    why = "transparent huge pages: '" + mode + "'";
    return -1;
  }
  const long kib = smaps_huge_kib(p);
  if (kib < 0) why = "/proc/self/smaps not readable";
  return kib;
#endif
}

TEST(Memory, ImagesOf2MiBOrMoreStartOnA2MiBPage) {
  Image<float> big(1024, 1024, 1.5f);  // 4 MiB
  EXPECT_EQ(uintptr_t(big.data.data()) % kHugePage, 0u);
  EXPECT_EQ(big.at(1023, 1023), 1.5f);
  Image<uint64_t> odd(1000, 333, 7);  // 2.5 MiB, not a whole number of pages
  EXPECT_EQ(uintptr_t(odd.data.data()) % kHugePage, 0u);
  EXPECT_EQ(odd.data.back(), 7u);
  // Smaller images come from operator new, and keep their values as ever.
  Image<uint8_t> small(64, 48, 3);
  EXPECT_EQ(std::accumulate(small.data.begin(), small.data.end(), 0), 3 * 64 * 48);
  const Image<float> copy = big;
  EXPECT_EQ(copy.data, big.data);
  // A resize within the capacity keeps the storage (no allocation per frame).
  const float* before = big.data.data();
  big.resize(512, 512, 2.0f);
  big.reshape(1024, 1024);
  EXPECT_EQ(big.data.data(), before);
  EXPECT_EQ(big.at(0, 0), 2.0f);
}

// Where the kernel backs madvised memory with huge pages, a large image is
// in them from its first touch, however much the process allocated and
// freed before (with posix_memalign this failed when the whole suite ran in
// one process: malloc then served the image from its heap, in pages already
// touched). Skipped where THP is off or the mappings cannot be read, and,
// without a huge page, where the kernel has no free 2 MiB block left (a
// fragmented machine: nothing the library could change).
TEST(Memory, LargeImagesAreBackedByHugePages) {
  Image<uint64_t> keys(1024, 1024, ~uint64_t(0));  // 8 MiB, touched
  std::string why;
  const long kib = huge_kib_under_image(keys.data.data(), why);
  if (kib < 0) GTEST_SKIP() << why;
  if (kib < 2048 && free_huge_blocks() == 0) GTEST_SKIP() << "the kernel has no free 2 MiB block (/proc/buddyinfo)";
  EXPECT_GE(kib, 2048) << "no 2 MiB page under an 8 MiB image (THP mode " << thp_mode() << ", free 2 MiB blocks "
                       << free_huge_blocks() << ")";
}

// Images of 256 KiB .. 2 MiB share 2 MiB pages: blocks handed out from a
// chunk never overlap, a freed block's chunk stays mapped while it holds
// others, and a chunk whose blocks are all freed is filled again.
TEST(Memory, MediumImagesShareHugePagesWithoutOverlap) {
  std::mt19937 rng(4);
  std::vector<Image<uint32_t>> images;
  std::vector<uint32_t> stamp;
  for (int round = 0; round < 6; ++round) {
    for (int k = 0; k < 7; ++k) {
      const int w = 256 + int(rng() % 400), h = 256 + int(rng() % 300);  // 256 KiB .. 1.6 MiB
      images.emplace_back(w, h, uint32_t(rng()));
      stamp.push_back(images.back().data[0]);
    }
    // Free every other one (their chunks keep the rest), then check all.
    for (size_t i = round % 2; i < images.size(); i += 2) images[i] = Image<uint32_t>();
    for (size_t i = 0; i < images.size(); ++i) {
      if (images[i].data.empty()) continue;
      const uint32_t v = stamp[i];
      for (uint32_t x : images[i].data)
        if (x != v) FAIL() << "image " << i << " overwritten (round " << round << ")";
    }
  }
  images.clear();
  Image<uint8_t> again(1024, 1024, 9);  // 1 MiB, from a chunk refilled or new
  EXPECT_EQ(std::accumulate(again.data.begin(), again.data.end(), size_t(0)), size_t(9) << 20);
  std::string why;
  const long kib = huge_kib_under_image(again.data.data(), why);
  if (kib >= 0) {
    EXPECT_GE(kib, 2048) << "no 2 MiB page under a 1 MiB image (THP mode " << thp_mode() << ")";
  }
}

TEST(Memory, AdvisingHugePagesKeepsTheContents) {
  std::vector<uint32_t> v(3'000'000);  // 12 MB: a few whole 2 MiB pages inside
  std::iota(v.begin(), v.end(), 0u);
  advise_huge_pages(v.data(), v.size() * sizeof(uint32_t));  // granted or not
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i] != uint32_t(i)) FAIL() << "word " << i << " changed";
  // No whole 2 MiB page in it: nothing to ask, so nothing refused.
  std::vector<uint32_t> few(1000, 5u);
  EXPECT_TRUE(advise_huge_pages(few.data(), few.size() * sizeof(uint32_t)));
  EXPECT_EQ(few[999], 5u);
}

// The readers reserve a cloud's arrays and advise them into huge pages
// before the first touch (CloudBuilder::reserve). A 3M-point PLY's 36 MB of
// positions are in 2 MiB pages as loaded (above glibc's largest mmap
// threshold, 32 MiB, they are a mapping of their own, untouched; a smaller
// array may reuse heap pages already touched, which the advice leaves be).
// Skipped as the test above.
TEST(Memory, LoadedPointsAreInHugePages) {
  PointCloud c = test::random_cube(3'000'000, -1, 1, 6, false);
  const std::string path = test::temp_dir("memory") + "/points.ply";
  write_ply(path, c);
  c = PointCloud();
  const PointCloud r = read_cloud(path);
  ASSERT_EQ(r.size(), 3'000'000u);
  std::filesystem::remove(path);
  // (The advice covers the whole 2 MiB pages inside the array, a mapping
  // of its own from the first 2 MiB boundary.)
  const uintptr_t inside = (uintptr_t(r.positions.data()) + kHugePage - 1) & ~uintptr_t(kHugePage - 1);
  std::string why;
  const long kib = huge_kib_under_image(reinterpret_cast<const void*>(inside), why);
  if (kib < 0) GTEST_SKIP() << why;
  if (kib < 2048 && free_huge_blocks() == 0) GTEST_SKIP() << "the kernel has no free 2 MiB block (/proc/buddyinfo)";
  EXPECT_GE(kib, 2048) << "no 2 MiB page under 36 MB of loaded positions (THP mode " << thp_mode() << ")";
}

// Moving the points into huge pages changes no frame.
TEST(Memory, PointsInHugePagesGiveTheSameFrames) {
  PointCloud c = test::random_cube(400'000, -1, 1, 5, true);  // 4.8 MB of positions
  std::mt19937 rng(2);
  for (size_t i = 0; i < c.size(); ++i) c.colors.push_back(uint32_t(rng()) & 0xffffffu);
  const Camera cam = look_at({0.3, -2.5, 0.4}, {0, 0, 0}, {0, 0, 1}, 60, 160, 120);
  Renderer r(c);
  RenderOptions o;
  const Frame a = r.render(cam, o);
  const std::vector<Vec3f> positions = c.positions;
  r.use_huge_pages();
  ASSERT_EQ(c.positions.size(), positions.size());
  EXPECT_EQ(std::memcmp(c.positions.data(), positions.data(), positions.size() * sizeof(Vec3f)), 0);
  const Frame b = r.render(cam, o);
  EXPECT_EQ(a.color.data, b.color.data);
  EXPECT_EQ(a.depth.data, b.depth.data);
  EXPECT_EQ(a.mask.data, b.mask.data);
}

}  // namespace
}  // namespace ssvis
