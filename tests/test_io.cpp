// Readers and writers: round trips, every format variant, and every kind of
// bad input (a clear Error(Input) naming the file and the place).
#include <gtest/gtest.h>

#include <omp.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>
#include <set>

#include "helpers.hpp"
#include "io/io_common.hpp"
#include "ssvis/error.hpp"
#include "ssvis/io.hpp"
#include "ssvis/render.hpp"

using namespace ssvis;
using ssvis::test::read_file;
using ssvis::test::temp_dir;
using ssvis::test::write_file;

namespace {

std::string dir() {
  static const std::string d = temp_dir("io");
  return d;
}

// Expects read_cloud(path) to throw Error(Input) whose message names the
// file and contains `where` (e.g. "line 5" or "byte").
void expect_bad(const std::string& name, const std::string& bytes, const std::string& where) {
  const std::string path = dir() + "/" + name;
  write_file(path, bytes);
  try {
    read_cloud(path);
    ADD_FAILURE() << name << ": no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input) << name;
    const std::string m = e.what();
    EXPECT_NE(m.find(path), std::string::npos) << name << ": message lacks the path: " << m;
    EXPECT_NE(m.find(where), std::string::npos) << name << ": message lacks '" << where << "': " << m;
  }
}

PointCloud read_text_file(const std::string& name, const std::string& bytes) {
  const std::string path = dir() + "/" + name;
  write_file(path, bytes);
  return read_cloud(path);
}

Vec3d world(const PointCloud& c, size_t i) {
  const Vec3f p = c.positions[i];
  return {c.offset[0] + p.x, c.offset[1] + p.y, c.offset[2] + p.z};
}

template <class T>
void put(std::string& s, T v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <class T>
void put_be(std::string& s, T v) {
  char b[sizeof v];
  std::memcpy(b, &v, sizeof v);
  for (size_t i = 0; i < sizeof v; ++i) s.push_back(b[sizeof v - 1 - i]);
}

}  // namespace

// ---- PLY

TEST(Ply, RoundTripKeepsPointsColorsIntensityAndLargeCoordinates) {
  PointCloud c;
  c.offset = {589500.0, 4200000.0, 10.0};
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-50, 50);
  for (int i = 0; i < 1000; ++i) {
    c.positions.push_back({u(rng), u(rng), u(rng)});
    c.colors.push_back(pack_rgb(uint32_t(i % 256), uint32_t((i * 7) % 256), uint32_t((i * 13) % 256)));
    c.intensity.push_back(float(i) * 0.5f);
  }
  const std::string path = dir() + "/round.ply";
  write_ply(path, c);
  PointCloud r = read_cloud(path);
  ASSERT_EQ(r.size(), c.size());
  ASSERT_TRUE(r.has_color());
  ASSERT_TRUE(r.has_intensity());
  for (size_t i = 0; i < c.size(); ++i) {
    const Vec3d a = world(c, i), b = world(r, i);
    for (int k = 0; k < 3; ++k) ASSERT_NEAR(a[k], b[k], 1e-5) << "point " << i;
    ASSERT_EQ(r.colors[i], c.colors[i]) << "point " << i;
    ASSERT_EQ(r.intensity[i], c.intensity[i]) << "point " << i;
  }
}

TEST(Ply, LargeBinaryReadsTheSameOnAnyThreadCount) {
  // Enough vertices that the parallel read splits them; big endian shorts
  // and unsigned colors from a float, so the per-type loads are all used.
  const int n = 60000;
  std::string head = "ply\nformat binary_big_endian 1.0\nelement vertex " + std::to_string(n) +
                     "\nproperty double x\nproperty short y\nproperty float z\nproperty uchar red\n"
                     "property ushort green\nproperty float blue\nproperty int intensity\nend_header\n";
  auto be = [](std::string& s, auto v) {
    char b[sizeof v];
    std::memcpy(b, &v, sizeof v);
    for (size_t i = sizeof v; i-- > 0;) s.push_back(b[i]);
  };
  std::string data;
  for (int i = 0; i < n; ++i) {
    be(data, 1000.25 + i);
    be(data, int16_t(i % 3000 - 1500));
    be(data, float(i) * 0.5f);
    be(data, uint8_t(i % 256));
    be(data, uint16_t(i % 256));
    be(data, float(i % 7) / 6.0f);
    be(data, int32_t(i - 100));
  }
  std::vector<PointCloud> got;
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    got.push_back(read_text_file("large_be.ply", head + data));
  }
  set_thread_count(0);
  const PointCloud& c = got[0];
  ASSERT_EQ(c.size(), size_t(n));
  for (int i = 0; i < n; i += 997) {
    EXPECT_EQ(world(c, size_t(i)), (Vec3d{1000.25 + i, double(i % 3000 - 1500), double(float(i) * 0.5f)})) << i;
    EXPECT_EQ(c.intensity[size_t(i)], float(i - 100)) << i;
  }
  EXPECT_EQ(c.offset, (std::array<double, 3>{1000, -1500, 0})) << "from the first vertex";
  EXPECT_EQ(got[1].positions.size(), c.positions.size());
  for (size_t i = 0; i < c.size(); ++i) {
    ASSERT_EQ(got[1].positions[i].x, c.positions[i].x) << i;
    ASSERT_EQ(got[1].positions[i].y, c.positions[i].y) << i;
    ASSERT_EQ(got[1].positions[i].z, c.positions[i].z) << i;
  }
  EXPECT_EQ(got[1].colors, c.colors);
  EXPECT_EQ(got[1].intensity, c.intensity);
  // Two vertices that are not finite, far apart: the first is named, on any
  // thread count.
  const size_t record = 8 + 2 + 4 + 1 + 2 + 4 + 4;
  std::string bad = data;
  for (size_t v : {size_t(41234), size_t(7001)}) {
    std::string nan;
    be(nan, double(NAN));
    bad.replace(v * record, 8, nan);
  }
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    expect_bad("large_nan.ply", head + bad, "vertex 7001:");
  }
  set_thread_count(0);
}

TEST(Ply, AsciiWithFacesAndOtherProperties) {
  const PointCloud c = read_text_file("a.ply",
                                      "ply\r\nformat ascii 1.0\r\ncomment hi\r\n"
                                      "element vertex 2\r\nproperty float x\r\nproperty float y\r\n"
                                      "property float z\r\nproperty float nx\r\nproperty uchar red\r\n"
                                      "property uchar green\r\nproperty uchar blue\r\n"
                                      "element face 1\r\nproperty list uchar int vertex_indices\r\n"
                                      "end_header\r\n1 2 3 0.5 10 20 30\r\n-1 -2 -3 0.1 255 0 7\r\n3 0 1 1\r\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_DOUBLE_EQ(world(c, 1)[2], -3.0);
  EXPECT_EQ(c.colors[0], pack_rgb(10, 20, 30));
  EXPECT_EQ(c.colors[1], pack_rgb(255, 0, 7));
}

TEST(Ply, BinaryBigEndianDoubleWithUshortColorsAndAListBeforeVertices) {
  std::string s =
      "ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty list uchar float k\n"
      "element vertex 2\nproperty double x\nproperty double y\nproperty double z\n"
      "property ushort red\nproperty ushort green\nproperty ushort blue\nproperty float intensity\n"
      "end_header\n";
  s.push_back(char(2));
  put_be(s, 1.0f);
  put_be(s, 2.0f);
  for (int i = 0; i < 2; ++i) {
    put_be(s, 589500.25 + i);
    put_be(s, -3.5);
    put_be(s, 100.0);
    put_be(s, uint16_t(65535));
    put_be(s, uint16_t(257 * 10));
    put_be(s, uint16_t(0));
    put_be(s, 7.5f);
  }
  const PointCloud c = read_text_file("be.ply", s);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_NEAR(world(c, 1)[0], 589501.25, 1e-6);
  EXPECT_NEAR(world(c, 0)[1], -3.5, 1e-6);
  EXPECT_EQ(c.colors[0], pack_rgb(255, 10, 0));
  EXPECT_EQ(c.intensity[1], 7.5f);
}

TEST(Ply, FloatColorsAndIntegerCoordinates) {
  std::string s =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty int x\nproperty short y\n"
      "property uchar z\nproperty float r\nproperty float g\nproperty float b\nend_header\n";
  put(s, int32_t(-7));
  put(s, int16_t(300));
  put(s, uint8_t(9));
  put(s, 1.0f);
  put(s, 0.5f);
  put(s, 0.0f);
  const PointCloud c = read_text_file("int.ply", s);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(world(c, 0), (Vec3d{-7, 300, 9}));
  EXPECT_EQ(c.colors[0], pack_rgb(255, 128, 0));
}

TEST(Ply, BinaryVerticesWithAListProperty) {
  std::string s =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
      "property list uchar int ids\nproperty float y\nproperty float z\nend_header\n";
  put(s, 1.0f), s.push_back(char(2)), put(s, int32_t(5)), put(s, int32_t(6)), put(s, 2.0f), put(s, 3.0f);
  put(s, 4.0f), s.push_back(char(0)), put(s, 5.0f), put(s, 6.0f);
  const PointCloud c = read_text_file("list.ply", s);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 1), (Vec3d{4, 5, 6}));
}

TEST(Ply, BadInput) {
  const std::string head =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  std::string data;
  for (int i = 0; i < 8; ++i) put(data, 1.0f);  // 2 2/3 vertices
  expect_bad("trunc.ply", head + data, "byte");
  expect_bad("magic.ply", "plx\n", "not a PLY");
  expect_bad("noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "end_header");
  expect_bad("type.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n", "line 4");
  expect_bad("fmt.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n", "line 2");
  expect_bad("count.ply", "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n", "line 3");
  expect_bad("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", "lacks x, y or z");
  expect_bad("short.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n", "line 9");
  expect_bad("word.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 two 3\n", "line 8");
  expect_bad("inf.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 inf 3\n", "not finite");
  expect_bad("nan.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 1 3\n", "line 8");
  std::string nanbin = head;
  for (int i = 0; i < 9; ++i) put(nanbin, i == 4 ? NAN : 1.0f);
  expect_bad("nanbin.ply", nanbin, "vertex 1");
  expect_bad("empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n", "no points");
  expect_bad("huge.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty float x\nproperty float y\nproperty float z\nend_header\n", "byte");
  expect_bad("nofile.ply", "", "not a PLY");
}

// ---- PCD

namespace {

const char* kPcdHead =
    "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
    "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";

float rgb_float(uint32_t r, uint32_t g, uint32_t b) {
  const uint32_t bits = (r << 16) | (g << 8) | b;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

// LZF with literal runs only: valid input for any LZF decoder.
std::string lzf_literals(const std::string& in) {
  std::string out;
  for (size_t i = 0; i < in.size(); i += 32) {
    const size_t n = std::min<size_t>(32, in.size() - i);
    out.push_back(char(n - 1));
    out.append(in, i, n);
  }
  return out;
}

}  // namespace

TEST(Pcd, AsciiBinaryAndCompressedAgree) {
  const float pts[3][3] = {{1, 2, 3}, {NAN, NAN, NAN}, {-4, 5.5f, 6}};
  const uint32_t cols[3][3] = {{255, 0, 0}, {0, 0, 0}, {1, 2, 3}};
  // ascii
  std::string a = std::string(kPcdHead) + "DATA ascii\n";
  for (int i = 0; i < 3; ++i) {
    char line[200];
    uint32_t bits = (cols[i][0] << 16) | (cols[i][1] << 8) | cols[i][2];
    float f;
    std::memcpy(&f, &bits, 4);
    std::snprintf(line, sizeof line, "%g %g %g %.9g\n", pts[i][0], pts[i][1], pts[i][2], double(f));
    a += line;
  }
  // binary: records x y z rgb
  std::string b = std::string(kPcdHead) + "DATA binary\n";
  std::string soa[4];
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) put(b, pts[i][k]), put(soa[k], pts[i][k]);
    const float f = rgb_float(cols[i][0], cols[i][1], cols[i][2]);
    put(b, f), put(soa[3], f);
  }
  // binary_compressed: fields one after another, LZF
  const std::string raw = soa[0] + soa[1] + soa[2] + soa[3];
  const std::string z = lzf_literals(raw);
  std::string c = std::string(kPcdHead) + "DATA binary_compressed\n";
  put(c, uint32_t(z.size()));
  put(c, uint32_t(raw.size()));
  c += z;
  for (const auto& [name, bytes] : {std::pair{"a.pcd", a}, {"b.pcd", b}, {"c.pcd", c}}) {
    const PointCloud p = read_text_file(name, bytes);
    ASSERT_EQ(p.size(), 2u) << name << ": the NaN point is skipped";
    EXPECT_EQ(world(p, 1), (Vec3d{-4, 5.5, 6})) << name;
    EXPECT_EQ(p.colors[0], pack_rgb(255, 0, 0)) << name;
    EXPECT_EQ(p.colors[1], pack_rgb(1, 2, 3)) << name;
  }
}

TEST(Pcd, LargeBinaryAndCompressedSkipNaNsAsOneByOne) {
  // More points than a part of the parallel read (65536), the first few
  // and many others NaN (an organized cloud's holes), so the offset comes
  // from a later point and the kept points shift; binary and compressed.
  const size_t n = 200000;
  auto value = [](size_t i, int k) {
    if (i < 3 || i % 7 == 0) return float(NAN);
    return float(500 + int(i % 1000)) + 0.25f * float(k) + (k == 2 ? float(i % 13) : 0.0f);
  };
  const std::string head = "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH " +
                           std::to_string(n) + "\nHEIGHT 1\nPOINTS " + std::to_string(n) + "\n";
  auto make = [&](size_t inf_at, size_t inf_at2) {
    std::string records, soa[4];
    for (size_t i = 0; i < n; ++i) {
      for (int k = 0; k < 3; ++k) {
        const float v = (i == inf_at || i == inf_at2) && k == 1 ? INFINITY : value(i, k);
        put(records, v), put(soa[k], v);
      }
      const float f = rgb_float(uint32_t(i % 256), 7, uint32_t(i % 3));
      put(records, f), put(soa[3], f);
    }
    const std::string raw = soa[0] + soa[1] + soa[2] + soa[3], z = lzf_literals(raw);
    std::string c = head + "DATA binary_compressed\n";
    put(c, uint32_t(z.size()));
    put(c, uint32_t(raw.size()));
    return std::pair{head + "DATA binary\n" + records, c + z};
  };
  const auto [binary, compressed] = make(n, n);
  std::vector<PointCloud> got;
  for (int threads : {1, 2})
    for (const std::string* bytes : {&binary, &compressed}) {
      set_thread_count(threads);
      got.push_back(read_text_file("large.pcd", *bytes));
    }
  set_thread_count(0);
  const PointCloud& c = got[0];
  std::vector<size_t> kept;
  for (size_t i = 0; i < n; ++i)
    if (!std::isnan(value(i, 0))) kept.push_back(i);
  ASSERT_EQ(c.size(), kept.size());
  EXPECT_EQ(c.offset, (std::array<double, 3>{double(std::round(value(kept[0], 0))), std::round(double(value(kept[0], 1))),
                                             std::round(double(value(kept[0], 2)))}))
      << "from the first point kept";
  for (size_t j = 0; j < kept.size(); j += 3333) {
    const size_t i = kept[j];
    EXPECT_EQ(world(c, j), (Vec3d{value(i, 0), value(i, 1), value(i, 2)})) << j;
    EXPECT_EQ(c.colors[j], pack_rgb(uint32_t(i % 256), 7, uint32_t(i % 3))) << j;
  }
  for (size_t g = 1; g < got.size(); ++g) {
    ASSERT_EQ(got[g].size(), c.size()) << g;
    for (size_t j = 0; j < c.size(); ++j) {
      ASSERT_EQ(got[g].positions[j].x, c.positions[j].x) << g << " " << j;
      ASSERT_EQ(got[g].positions[j].z, c.positions[j].z) << g << " " << j;
    }
    EXPECT_EQ(got[g].colors, c.colors) << g;
  }
  // Two infinite coordinates in different parts: the first is named.
  const auto [bad_binary, bad_compressed] = make(150001, 70001);
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    expect_bad("inf.pcd", bad_binary, "point 70001:");
    expect_bad("inf_c.pcd", bad_compressed, "point 70001:");
  }
  set_thread_count(0);
}

TEST(Pcd, IntensityAndCountsAboveOne) {
  const std::string s =
      "FIELDS x y z intensity normal\nSIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 3\n"
      "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3 40 0 0 1\n";
  const PointCloud p = read_text_file("i.pcd", s);
  ASSERT_EQ(p.size(), 1u);
  ASSERT_TRUE(p.has_intensity());
  EXPECT_EQ(p.intensity[0], 40.0f);
}

TEST(Pcd, LzfBackReferences) {
  // "abcabcabc": literal "abc", then a back reference of length 6, offset 3.
  const uint8_t in[] = {2, 'a', 'b', 'c', uint8_t((4 << 5) | 0), 2};
  uint8_t out[9];
  ASSERT_TRUE(io::lzf_decompress(in, sizeof in, out, sizeof out));
  EXPECT_EQ(std::string(reinterpret_cast<char*>(out), 9), "abcabcabc");
  const uint8_t bad[] = {2, 'a', 'b', 'c', uint8_t((4 << 5) | 0), 9};  // offset before start
  EXPECT_FALSE(io::lzf_decompress(bad, sizeof bad, out, sizeof out));
  EXPECT_FALSE(io::lzf_decompress(in, sizeof in, out, 8));  // output too small
}

TEST(Pcd, BadInput) {
  std::string trunc = std::string(kPcdHead) + "DATA binary\n";
  for (int i = 0; i < 10; ++i) put(trunc, 1.0f);
  expect_bad("trunc.pcd", trunc, "byte");
  expect_bad("nodata.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n", "no DATA");
  expect_bad("size.pcd", "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n", "line 2");
  expect_bad("type.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nPOINTS 1\nDATA ascii\n", "line 3");
  expect_bad("f16.pcd", "FIELDS x y z\nSIZE 2 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n", "unsupported TYPE");
  expect_bad("wh.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n", "differs from POINTS");
  expect_bad("short.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\nDATA ascii\n1 2 3\n", "line 8");
  expect_bad("vals.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2\n", "line 7");
  expect_bad("inf.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 inf 2\n", "infinite");
  expect_bad("allnan.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\nnan nan nan\n", "no points");
  expect_bad("kind.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA zipped\n", "unknown DATA");
  std::string lzf = std::string(kPcdHead) + "DATA binary_compressed\n";
  put(lzf, uint32_t(4));
  put(lzf, uint32_t(48));
  lzf += std::string("\x05\x01\x02\x03", 4);
  expect_bad("lzf.pcd", lzf, "corrupt LZF");
  std::string lzfsize = std::string(kPcdHead) + "DATA binary_compressed\n";
  put(lzfsize, uint32_t(1000));
  put(lzfsize, uint32_t(48));
  expect_bad("lzfsize.pcd", lzfsize, "runs past the end");
}

// ---- LAS

namespace {

// A LAS file with the given version, point format and points (x, y, z in
// world units; scale 0.001, offset (589000, 4200000, 0)).
std::string make_las(int minor, int format, const std::vector<std::array<double, 3>>& pts,
                     const std::vector<std::array<uint16_t, 3>>& rgb, int extra_bytes = 0) {
  const int rec_min[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
  const int rgb_off[11] = {-1, -1, 20, 28, -1, 28, -1, 30, 30, -1, 30};
  const uint16_t header = minor >= 4 ? 375 : minor == 3 ? 235 : 227;
  const uint16_t rec = uint16_t(rec_min[format] + extra_bytes);
  std::string h(header, '\0');
  std::memcpy(&h[0], "LASF", 4);
  h[24] = 1, h[25] = char(minor);
  auto set = [&](size_t at, auto v) { std::memcpy(&h[at], &v, sizeof v); };
  set(94, header);
  set(96, uint32_t(header));
  h[104] = char(format);
  set(105, rec);
  set(107, uint32_t(format >= 6 ? 0 : pts.size()));
  const double scale = 0.001, off[3] = {589000, 4200000, 0};
  for (int a = 0; a < 3; ++a) set(131 + 8 * a, scale), set(155 + 8 * a, off[a]);
  if (minor >= 4) set(247, uint64_t(pts.size()));
  std::string s = h;
  for (size_t i = 0; i < pts.size(); ++i) {
    std::string r(rec, '\0');
    for (int a = 0; a < 3; ++a) {
      const int32_t v = int32_t(std::llround((pts[i][size_t(a)] - off[a]) / scale));
      std::memcpy(&r[size_t(4 * a)], &v, 4);
    }
    const uint16_t inten = uint16_t(100 + i);
    std::memcpy(&r[12], &inten, 2);
    if (rgb_off[format] >= 0)
      for (int k = 0; k < 3; ++k) std::memcpy(&r[size_t(rgb_off[format] + 2 * k)], &rgb[i][size_t(k)], 2);
    s += r;
  }
  return s;
}

}  // namespace

TEST(Las, FormatsScaleOffsetColorsAndPrecision) {
  const std::vector<std::array<double, 3>> pts = {{589500.123, 4200100.456, 12.5}, {589501.001, 4200099.999, -3.25}};
  const std::vector<std::array<uint16_t, 3>> wide = {{65535, 0, 32768}, {256, 512, 1024}};
  const std::vector<std::array<uint16_t, 3>> narrow = {{255, 0, 128}, {1, 2, 4}};
  struct Case { int minor, format, extra; bool color; };
  for (const Case& k : {Case{0, 0, 0, false}, Case{2, 1, 0, false}, Case{2, 2, 0, true}, Case{2, 3, 4, true},
                        Case{3, 5, 0, true}, Case{4, 6, 0, false}, Case{4, 7, 0, true}, Case{4, 8, 2, true},
                        Case{4, 10, 0, true}}) {
    for (bool w : {true, false}) {
      const std::string name = std::string("f") + std::to_string(k.format) + (w ? "w" : "n") + ".las";
      const PointCloud c = read_text_file(name, make_las(k.minor, k.format, pts, w ? wide : narrow, k.extra));
      ASSERT_EQ(c.size(), 2u) << name;
      for (size_t i = 0; i < 2; ++i)
        for (int a = 0; a < 3; ++a) EXPECT_NEAR(world(c, i)[size_t(a)], pts[i][size_t(a)], 1e-6) << name;
      ASSERT_TRUE(c.has_intensity());
      EXPECT_EQ(c.intensity[1], 101.0f);
      EXPECT_EQ(c.has_color(), k.color) << name;
      if (k.color) {
        EXPECT_EQ(c.colors[0], pack_rgb(255, 0, 128)) << name;
        EXPECT_EQ(c.colors[1], w ? pack_rgb(1, 2, 4) : pack_rgb(1, 2, 4)) << name;
      }
    }
  }
}

TEST(Las, LargeFileReadsTheSameOnAnyThreadCount) {
  // More points than the colors' first look (65536 records), so that a
  // 16-bit color past it must be found by the parallel scan.
  const size_t n = 70000;
  std::vector<std::array<double, 3>> pts(n);
  std::vector<std::array<uint16_t, 3>> rgb(n);
  for (size_t i = 0; i < n; ++i) {
    pts[i] = {589500 + 0.001 * double(i), 4200100 - 0.002 * double(i), double(i % 100)};
    rgb[i] = {uint16_t(i % 256), uint16_t((i * 3) % 256), 7};
  }
  for (bool wide : {false, true}) {
    if (wide) rgb[69001] = {300, 0, 0};
    std::vector<PointCloud> got;
    for (int threads : {1, 2}) {
      set_thread_count(threads);
      got.push_back(read_text_file("large.las", make_las(2, 2, pts, rgb)));
    }
    set_thread_count(0);
    const PointCloud& c = got[0];
    ASSERT_EQ(c.size(), n);
    for (size_t i = 0; i < n; i += 4999) {
      // (Up to 140 units from the offset: float keeps 8e-6 there.)
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(world(c, i)[size_t(a)], pts[i][size_t(a)], 1e-5) << i;
      EXPECT_EQ(c.intensity[i], float(uint16_t(100 + i))) << i;
      const uint32_t r = rgb[i][0], g = rgb[i][1], b = rgb[i][2];
      EXPECT_EQ(c.colors[i], wide ? pack_rgb(r >> 8, g >> 8, b >> 8) : pack_rgb(r, g, b)) << i << (wide ? " wide" : "");
    }
    for (size_t i = 0; i < n; ++i) {
      ASSERT_EQ(got[1].positions[i].x, c.positions[i].x) << i;
      ASSERT_EQ(got[1].positions[i].y, c.positions[i].y) << i;
      ASSERT_EQ(got[1].positions[i].z, c.positions[i].z) << i;
    }
    EXPECT_EQ(got[1].colors, c.colors);
    EXPECT_EQ(got[1].intensity, c.intensity);
    EXPECT_EQ(got[1].offset, c.offset);
  }
}

TEST(Las, BadInput) {
  const std::vector<std::array<double, 3>> pts = {{589500, 4200100, 1}, {589501, 4200101, 2}};
  const std::vector<std::array<uint16_t, 3>> rgb = {{1, 2, 3}, {4, 5, 6}};
  const std::string good = make_las(2, 2, pts, rgb);
  expect_bad("trunc.las", good.substr(0, good.size() - 5), "file ends inside the point data");
  expect_bad("short.las", good.substr(0, 100), "too short");
  std::string sig = good;
  sig[0] = 'X';
  expect_bad("sig.las", sig, "byte 0");
  std::string ver = good;
  ver[25] = 9;
  expect_bad("ver.las", ver, "byte 24");
  std::string laz = good;
  laz[104] = char(2 | 0x80);
  expect_bad("laz.las", laz, "LAZ");
  std::string fmt = good;
  fmt[104] = 11;
  expect_bad("fmt.las", fmt, "byte 104");
  std::string rec = good;
  rec[105] = 10, rec[106] = 0;
  expect_bad("rec.las", rec, "byte 105");
  std::string scale = good;
  const double zero = 0;
  std::memcpy(&scale[131], &zero, 8);
  expect_bad("scale.las", scale, "byte 131");
  expect_bad("empty.las", make_las(2, 2, {}, {}), "no points");
  expect_bad("x.laz", good, "LAZ");
}

// ---- text

TEST(Text, ColumnsByCountAndHeader) {
  PointCloud c = read_text_file("a.xyz", "1 2 3\n4 5 6\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_FALSE(c.has_color());
  c = read_text_file("b.txt", "# comment\n1,2,3,10,20,30\n\n4;5;6;0;0;255\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.colors[1], pack_rgb(0, 0, 255));
  c = read_text_file("c.pts", "2\n1 2 3 -50 10 20 30\n4 5 6 7 1 1 1\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.intensity[0], -50.0f);
  EXPECT_EQ(c.colors[0], pack_rgb(10, 20, 30));
  c = read_text_file("d.csv", "Red,Green,Blue,X,Y,Z\n1.0,0.5,0,7,8,9\n0,0,0,1,1,1\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 0), (Vec3d{7, 8, 9}));
  EXPECT_EQ(c.colors[0], pack_rgb(255, 128, 0)) << "0..1 colors are scaled";
  c = read_text_file("e.xyz", "1 2 3 4\n5 6 7 8\n");
  EXPECT_EQ(c.intensity[1], 8.0f);
  // A header after "//", with or without a space: the marker names no column.
  for (const char* head : {"//X Y Z R G B", "// X Y Z R G B", "// Z Y X B G R", "//X,Y,Z,R,G,B", "// X, Y, Z, R, G, B"}) {
    c = read_text_file("f.xyz", std::string(head) + "\n1 2 3 40 50 60\n");
    ASSERT_EQ(c.size(), 1u) << head;
    const bool swapped = head[3] == 'Z';
    EXPECT_EQ(world(c, 0), swapped ? (Vec3d{3, 2, 1}) : (Vec3d{1, 2, 3})) << head;
    EXPECT_EQ(c.colors[0], swapped ? pack_rgb(60, 50, 40) : pack_rgb(40, 50, 60)) << head;
  }
  // Comma-separated headers keep their empty fields: pandas writes an
  // unnamed index column first (",x,y,z"), so x is the second column.
  c = read_text_file("g.csv", ",x,y,z,red,green,blue\n0,1,2,3,10,20,30\n1,4,5,6,0,0,0\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 0), (Vec3d{1, 2, 3}));
  EXPECT_EQ(world(c, 1), (Vec3d{4, 5, 6}));
  EXPECT_EQ(c.colors[0], pack_rgb(10, 20, 30));
  c = read_text_file("h.csv", "\"x\" ; \"y\" ; \"z\"\n1;2;3\n");
  EXPECT_EQ(world(c, 0), (Vec3d{1, 2, 3}));
  // Semicolons in the first data line make commas decimal marks, as
  // spreadsheets write in many locales; a value with two commas is then no
  // number. Without a semicolon, commas separate values, and semicolons do
  // anywhere.
  c = read_text_file("eu.csv", "X;Y;Z;Intensity\n1,5;-2,25;3;7,5\n4;5,5 ; 6,125;0\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 0), (Vec3d{1.5, -2.25, 3}));
  EXPECT_EQ(world(c, 1), (Vec3d{4, 5.5, 6.125}));
  EXPECT_EQ(c.intensity[0], 7.5f);
  expect_bad("eu_bad.csv", "1,5;2,5;3,5\n1,5,0;2;3\n", "line 2: '1,5,0' is not a number");
  c = read_text_file("mixed.csv", "1,2,3\n4;5;6\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 1), (Vec3d{4, 5, 6}));
  // A UTF-8 byte order mark before the first line (spreadsheets write one)
  // hides neither the first point nor the header's first name.
  c = read_text_file("bom.csv", "\xef\xbb\xbf" "1,2,3\n4,5,6\n");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(world(c, 0), (Vec3d{1, 2, 3}));
  c = read_text_file("bom_head.csv", "\xef\xbb\xbf" "Red,Green,Blue,X,Y,Z\n1,2,3,7,8,9\n");
  ASSERT_EQ(c.size(), 1u);
  ASSERT_TRUE(c.has_color());
  EXPECT_EQ(c.colors[0], pack_rgb(1, 2, 3));
  EXPECT_EQ(world(c, 0), (Vec3d{7, 8, 9}));
}

TEST(Text, LargeFilesReadInPartsAsLineByLine) {
  // About 9 MB: three parts of 4 MiB of whole lines (read_text), with
  // comments and blank lines in each, colors 0..1 but for one value in the
  // last part (so all are 0..255), and a header.
  std::string text = "X Y Z Intensity R G B\n";
  const size_t n = 300000;
  for (size_t i = 0; i < n; ++i) {
    if (i % 1000 == 7) text += "# a comment\n\n";
    const bool big = i == n - 5;
    text += std::to_string(1000 + int(i % 5000)) + "." + std::to_string(i % 10) + " " + std::to_string(-int(i % 777)) +
            " " + std::to_string(i % 31) + " " + std::to_string(i % 100) + " " + (big ? "2" : "0.5") + " 0.25 " +
            (i % 2 ? "1" : "0") + "\n";
  }
  ASSERT_GT(text.size(), size_t(8) << 20);
  std::vector<PointCloud> got;
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    got.push_back(read_text_file("large.xyz", text));
  }
  set_thread_count(0);
  const PointCloud& c = got[0];
  ASSERT_EQ(c.size(), n);
  for (size_t i = 0; i < n; i += 12345) {
    EXPECT_EQ(world(c, i), (Vec3d{1000 + double(i % 5000) + 0.1 * double(i % 10), -double(i % 777), double(i % 31)})) << i;
    EXPECT_EQ(c.intensity[i], float(i % 100)) << i;
    EXPECT_EQ(c.colors[i], pack_rgb(i == n - 5 ? 2 : 1, 0, i % 2)) << i << ": 0..255, one value being over 1";
  }
  for (size_t i = 0; i < n; ++i) {
    ASSERT_EQ(got[1].positions[i].x, c.positions[i].x) << i;
    ASSERT_EQ(got[1].positions[i].y, c.positions[i].y) << i;
  }
  EXPECT_EQ(got[1].colors, c.colors);
  EXPECT_EQ(got[1].intensity, c.intensity);
  // A bad value deep in the last part, and one in the second: the first is
  // named, by its line in the file (the header and the comment lines count).
  std::string bad = text;
  auto line_start = [&](size_t line) {  // 1-based
    size_t at = 0;
    for (size_t l = 1; l < line; ++l) at = bad.find('\n', at) + 1;
    return at;
  };
  for (size_t line : {size_t(290001), size_t(150001)}) {
    const size_t at = line_start(line);
    bad.replace(at, bad.find(' ', at) - at, "1e999x");
  }
  for (int threads : {1, 2}) {
    set_thread_count(threads);
    expect_bad("large_bad.xyz", bad, "line 150001:");
  }
  set_thread_count(0);
}

TEST(Text, BadInput) {
  expect_bad("bad.xyz", "1 2 3\n4 5\n", "line 2");
  expect_bad("word.xyz", "1 2 3\n4 five 6\n", "line 2");
  expect_bad("inf.xyz", "1 2 3\n4 inf 6\n", "line 2");
  expect_bad("none.xyz", "hello\nworld\n", "no data line");
  expect_bad("empty.txt", "", "no data line");
  expect_bad("hdr.csv", "x,y,z,red,green,blue\n1,2,3\n", "line 2");
  expect_bad("neg.xyz", "1 2 3 -1 0 0\n", "line 1");
  expect_bad("x.foo", "1 2 3\n", "unknown extension");
}

// The readers' parts (io::Parts) shrunk to a few bytes or points, so that
// small files cross their boundaries as large ones do: every cloud and every
// error is the one the default parts give, on one thread and on two. Text
// with a header, comments, blank lines, CRLF endings and colors whose scale
// the last line decides; binary and compressed PCD with NaN points (the
// first ones too) and infinite ones; LAS with a 16-bit color in its last
// record; and each of them cut short at every tenth byte.
TEST(Io, SmallPartsGiveTheSameCloudsAndErrors) {
  std::vector<std::pair<std::string, std::string>> files;
  {
    std::string t = "// X Y Z R G B\r\n# comment\n\n";
    for (int i = 0; i < 40; ++i) {
      t += std::to_string(100 + i) + ".5 " + std::to_string(-i) + " 2." + std::to_string(i % 10) + " 0.5 " +
           (i == 39 ? "2" : "1") + " 0";
      t += i % 3 ? "\r\n" : "\n";
      if (i % 11 == 5) t += "# more\n\n";
    }
    files.emplace_back("a.xyz", t);
    std::string bad = t;
    bad.replace(bad.rfind("105.5"), 5, "1e999");
    files.emplace_back("bad.xyz", bad);
    files.emplace_back("short.xyz", "1 2 3\n4 5\n6 7 8\n");
    files.emplace_back("gray.pts", "7\n1 2 3 10\n4 5 6 20\n7 8 9 30\n");
  }
  {
    const size_t n = 23;
    const std::string head = "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH " +
                             std::to_string(n) + "\nHEIGHT 1\nPOINTS " + std::to_string(n) + "\n";
    for (size_t inf_at : {n, size_t(17)}) {
      std::string records, soa[4];
      for (size_t i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) {
          float v = i < 2 || i % 5 == 0 ? float(NAN) : float(i) + 0.5f * float(k);
          if (i == inf_at && k == 2) v = INFINITY;
          put(records, v), put(soa[k], v);
        }
        const float f = rgb_float(uint32_t(i), 7, 9);
        put(records, f), put(soa[3], f);
      }
      const std::string raw = soa[0] + soa[1] + soa[2] + soa[3], z = lzf_literals(raw);
      std::string c = head + "DATA binary_compressed\n";
      put(c, uint32_t(z.size()));
      put(c, uint32_t(raw.size()));
      const std::string tag = inf_at < n ? "inf" : "ok";
      files.emplace_back(tag + ".pcd", head + "DATA binary\n" + records);
      files.emplace_back(tag + "_lzf.pcd", c + z);
    }
  }
  {
    std::vector<std::array<double, 3>> pts;
    std::vector<std::array<uint16_t, 3>> rgb;
    for (int i = 0; i < 9; ++i)
      pts.push_back({589500.0 + i, 4200100.0 - i, double(i)}), rgb.push_back({uint16_t(i), 2, uint16_t(i == 8 ? 300 : 3)});
    files.emplace_back("wide.las", make_las(2, 2, pts, rgb));
    rgb.back()[2] = 3;
    files.emplace_back("narrow.las", make_las(2, 2, pts, rgb));
  }
  for (size_t f = 0, n = files.size(); f < n; ++f) {
    const std::string whole = files[f].second;  // (a copy: emplace_back may move the element)
    for (size_t cut = 1; cut < whole.size(); cut += 10) files.emplace_back(files[f].first, whole.substr(0, cut));
    for (size_t nl = whole.find('\n'); nl != std::string::npos && files[f].first.find(".pcd") == std::string::npos;
         nl = whole.find('\n', nl + 1))
      files.emplace_back(files[f].first, whole.substr(0, nl + 1));  // text cut after each line
  }

  struct Outcome {
    bool ok = false;
    PointCloud cloud;
    std::string error;
  };
  auto read = [](const std::string& name, const std::string& bytes, const io::Parts& parts) {
    Outcome o;
    try {
      o.cloud = io::read_cloud_bytes(name, reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), parts);
      o.ok = true;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Input) << name << ": " << e.what();
      o.error = e.what();
    }
    return o;
  };
  auto bits = [](const std::vector<Vec3f>& v) {
    std::vector<uint32_t> b(3 * v.size());
    if (!v.empty()) std::memcpy(b.data(), v.data(), b.size() * 4);  // (no null pointers to memcpy)
    return b;
  };
  size_t clouds = 0, errors = 0;
  for (const auto& [name, bytes] : files) {
    const Outcome want = read(name, bytes, io::Parts{});
    (want.ok ? clouds : errors)++;
    for (int threads : {1, 2}) {
      set_thread_count(threads);
      for (const io::Parts parts : {io::Parts{1, 1}, io::Parts{2, 2}, io::Parts{7, 3}, io::Parts{64, 5}}) {
        const Outcome got = read(name, bytes, parts);
        const std::string where = name + " (" + std::to_string(bytes.size()) + " bytes), parts " +
                                  std::to_string(parts.text_bytes) + "/" + std::to_string(parts.points) + ", " +
                                  std::to_string(threads) + " threads";
        ASSERT_EQ(got.ok, want.ok) << where << ": " << got.error << want.error;
        EXPECT_EQ(got.error, want.error) << where;
        EXPECT_EQ(bits(got.cloud.positions), bits(want.cloud.positions)) << where;
        EXPECT_EQ(got.cloud.offset, want.cloud.offset) << where;
        EXPECT_EQ(got.cloud.colors, want.cloud.colors) << where;
        EXPECT_EQ(got.cloud.intensity, want.cloud.intensity) << where;
      }
    }
  }
  set_thread_count(0);
  EXPECT_GT(clouds, 40u);
  EXPECT_GT(errors, 40u);
}

TEST(Io, MissingFile) {
  try {
    read_cloud(dir() + "/does_not_exist.ply");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    EXPECT_NE(std::string(e.what()).find("does_not_exist.ply"), std::string::npos);
  }
}

// ---- robustness: every truncation and many byte flips of valid files give
// a cloud or an Error(Input), never a crash or another exception.

TEST(Io, TruncationsAndByteFlipsNeverCrash) {
  std::string ply_bin;
  {
    PointCloud c;
    for (int i = 0; i < 20; ++i) c.positions.push_back({float(i), 1, 2}), c.colors.push_back(0x112233);
    write_ply(dir() + "/fz.ply", c);
    ply_bin = read_file(dir() + "/fz.ply");
  }
  std::string pcd = std::string(kPcdHead) + "DATA binary_compressed\n";
  {
    std::string raw;
    for (int i = 0; i < 12; ++i) put(raw, float(i));
    const std::string z = lzf_literals(raw);
    put(pcd, uint32_t(z.size()));
    put(pcd, uint32_t(raw.size()));
    pcd += z;
  }
  const std::vector<std::pair<std::string, std::string>> files = {
      {"fz.ply", ply_bin},
      {"fz2.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty list uchar int l\nend_header\n1 2 3 2 1 1\n4 5 6 0\n"},
      {"fz.pcd", pcd},
      {"fz.las", make_las(4, 7, {{589000, 4200000, 1}, {589001, 4200001, 2}}, {{1, 2, 3}, {4, 5, 6}})},
      {"fz.xyz", "x y z r g b\n1 2 3 4 5 6\n7 8 9 10 11 12\n"}};
  std::mt19937 rng(11);
  size_t ok = 0, errors = 0;
  for (const auto& [name, bytes] : files) {
    const std::string path = dir() + "/" + name;
    auto attempt = [&](const std::string& b) {
      write_file(path, b);
      try {
        read_cloud(path);
        ++ok;
      } catch (const Error& e) {
        EXPECT_EQ(e.kind(), ErrorKind::Input);
        ++errors;
      }
    };
    for (size_t n = 0; n < bytes.size(); ++n) attempt(bytes.substr(0, n));
    for (int k = 0; k < 300; ++k) {
      std::string b = bytes;
      const int flips = 1 + int(rng() % 4);
      for (int f = 0; f < flips; ++f) b[rng() % b.size()] = char(rng());
      attempt(b);
    }
  }
  EXPECT_GT(errors, 0u);
  EXPECT_GT(ok, 0u);
}

// ---- images

TEST(Images, PngAndPfmRoundTrip) {
  Image<Rgb8> c(3, 2);
  c.at(2, 1) = Rgb8{1, 2, 3};
  write_png(dir() + "/c.png", c);
  EXPECT_EQ(read_png_rgb(dir() + "/c.png").data, c.data);
  Image<float> d(3, 2, 0.0f);
  d.at(0, 0) = 1.5f;  // top-left
  d.at(2, 1) = 7.0f;  // bottom-right
  write_pfm(dir() + "/d.pfm", d);
  const std::string raw = read_file(dir() + "/d.pfm");
  ASSERT_EQ(raw.substr(0, 10), "Pf\n3 2\n-1\n");
  float first;
  std::memcpy(&first, raw.data() + 10, 4);
  EXPECT_EQ(first, 0.0f) << "rows are stored bottom to top";
  float last_of_bottom_row;
  std::memcpy(&last_of_bottom_row, raw.data() + 10 + 8, 4);
  EXPECT_EQ(last_of_bottom_row, 7.0f);
  EXPECT_EQ(read_pfm(dir() + "/d.pfm").data, d.data);
}

TEST(Images, UnwritablePathIsAnOutputError) {
  try {
    write_png("/nonexistent_dir/x.png", Image<Rgb8>(1, 1));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Output);
  }
}

// The PNG writer's own zlib stream (see image_io.cpp): its chunks, and the
// filter type of each row from the inflated IDAT data.
struct PngParts {
  std::vector<std::string> chunks;  // the chunk types in order
  std::string inflated;             // the IDAT data, inflated
};
PngParts png_parts(const std::string& bytes) {
  PngParts p;
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  std::string z;
  for (size_t i = 8; i + 12 <= bytes.size();) {
    const auto* b = reinterpret_cast<const uint8_t*>(bytes.data() + i);
    const size_t n = size_t(b[0]) << 24 | size_t(b[1]) << 16 | size_t(b[2]) << 8 | b[3];
    const std::string type = bytes.substr(i + 4, 4);
    p.chunks.push_back(type);
    if (type == "IDAT") z += bytes.substr(i + 8, n);
    i += 12 + n;
  }
  std::string out(1 << 24, '\0');
  uLongf len = uLongf(out.size());
  EXPECT_EQ(uncompress(reinterpret_cast<Bytef*>(out.data()), &len, reinterpret_cast<const Bytef*>(z.data()),
                       uLong(z.size())),
            Z_OK);
  out.resize(len);
  p.inflated = out;
  return p;
}

TEST(Images, PngRoundTripsThroughLibpngAtEverySize) {
  // Sizes from one pixel to several strips (a strip holds about 256 KiB of
  // filtered rows: 700 x 3 + 1 bytes a row gives 124 rows, so 300 rows make
  // three strips); smooth ramps (sub or up win), noise (none wins) and flat
  // runs, so every filter is chosen somewhere.
  std::mt19937 rng(7);
  for (auto [w, h] : {std::pair{1, 1}, {2, 1}, {1, 3}, {5, 4}, {700, 300}, {129, 2100}}) {
    Image<Rgb8> c(w, h);
    Image<uint8_t> g(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int band = (y / 7) % 3;
        const uint8_t v = band == 0 ? uint8_t(x + 2 * y) : band == 1 ? uint8_t(rng()) : uint8_t(y * 3);
        c.at(x, y) = Rgb8{v, uint8_t(v ^ 0x55), uint8_t(band == 1 ? rng() : x)};
        g.at(x, y) = v;
      }
    const std::string pc = dir() + "/c.png", pg = dir() + "/g.png";
    write_png(pc, c);
    write_png(pg, g);
    EXPECT_EQ(read_png_rgb(pc).data, c.data) << w << "x" << h;
    const Image<Rgb8> gray = read_png_rgb(pg);
    ASSERT_EQ(gray.data.size(), g.data.size());
    for (size_t i = 0; i < g.data.size(); ++i)
      ASSERT_EQ(gray.data[i], (Rgb8{g.data[i], g.data[i], g.data[i]})) << w << "x" << h << " pixel " << i;
    const PngParts p = png_parts(read_file(pc));
    ASSERT_EQ(p.inflated.size(), size_t(h) * (size_t(w) * 3 + 1));
    if (w == 700) {
      EXPECT_EQ(std::count(p.chunks.begin(), p.chunks.end(), "IDAT"), 3) << "one IDAT a strip";
      std::set<int> filters;
      for (int y = 0; y < h; ++y) filters.insert(p.inflated[size_t(y) * (size_t(w) * 3 + 1)]);
      EXPECT_EQ(filters, (std::set<int>{0, 1, 2}));
    }
    EXPECT_EQ(p.chunks.front(), "IHDR");
    EXPECT_EQ(p.chunks.back(), "IEND");
  }
}

TEST(Images, PngBytesDoNotDependOnTheThreadCount) {
  Image<Rgb8> c(640, 500);
  std::mt19937 rng(3);
  for (Rgb8& p : c.data) p = Rgb8{uint8_t(rng() % 4), uint8_t(rng()), 7};
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  write_png(dir() + "/one.png", c);
  omp_set_num_threads(2);
  write_png(dir() + "/two.png", c);
  omp_set_num_threads(threads);
  EXPECT_GT(png_parts(read_file(dir() + "/one.png")).chunks.size(), 4u) << "several strips";
  EXPECT_EQ(read_file(dir() + "/one.png"), read_file(dir() + "/two.png"));
}

TEST(Images, PngWriteErrorsAreOutputErrors) {
  auto kind_of = [](auto&& write) {
    try {
      write();
    } catch (const Error& e) {
      return std::pair{e.kind(), std::string(e.what())};
    }
    return std::pair{ErrorKind::Internal, std::string("no error")};
  };
  const auto empty = kind_of([] { write_png(dir() + "/e.png", Image<Rgb8>(0, 0)); });
  EXPECT_EQ(empty.first, ErrorKind::Output);
  EXPECT_NE(empty.second.find("0x0"), std::string::npos) << empty.second;
  EXPECT_FALSE(std::filesystem::exists(dir() + "/e.png"));
  // A device that takes no bytes: the write fails, and the device stays.
  if (std::filesystem::exists("/dev/full")) {
    const auto full = kind_of([] { write_png("/dev/full", Image<uint8_t>(64, 64)); });
    EXPECT_EQ(full.first, ErrorKind::Output);
    EXPECT_NE(full.second.find("write failed"), std::string::npos) << full.second;
    EXPECT_TRUE(std::filesystem::exists("/dev/full"));
  }
}
