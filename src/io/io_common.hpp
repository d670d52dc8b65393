// Shared pieces of the point cloud readers: a read-only file mapping, bounds-
// checked little/big endian loads, number parsing, and the cloud builder.
#pragma once
#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "ssvis/cloud.hpp"
#include "ssvis/error.hpp"
#include "ssvis/image.hpp"

namespace ssvis::io {

// The whole file, read-only, memory-mapped (nothing is copied).
class MappedFile {
 public:
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }
  std::string_view view() const { return {reinterpret_cast<const char*>(data_), size_}; }

 private:
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

[[noreturn]] inline void fail_at(const std::string& path, size_t byte, const std::string& msg) {
  fail_input(path + ": byte " + std::to_string(byte) + ": " + msg);
}
[[noreturn]] inline void fail_line(const std::string& path, size_t line, const std::string& msg) {
  fail_input(path + ": line " + std::to_string(line) + ": " + msg);
}

// Scalar types found in PLY, PCD and LAS.
enum class Scalar { I8, U8, I16, U16, I32, U32, I64, U64, F32, F64 };
int scalar_size(Scalar t);

// Loads a scalar at p (unaligned) in the given byte order and widens it.
// (Each size a fixed copy: through a copy of scalar_size(t) bytes, every
// value cost a call to memcpy, a third of a 10M-point PLY's load.)
template <class T>
T load_order(const uint8_t* p, bool big_endian) {
  T v;
  if constexpr (sizeof(T) == 1) {
    std::memcpy(&v, p, 1);
  } else {
    using U = std::conditional_t<sizeof(T) == 2, uint16_t, std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>>;
    U u;
    std::memcpy(&u, p, sizeof u);
    if (big_endian) {
      if constexpr (sizeof(T) == 2) u = __builtin_bswap16(u);
      if constexpr (sizeof(T) == 4) u = __builtin_bswap32(u);
      if constexpr (sizeof(T) == 8) u = __builtin_bswap64(u);
    }
    std::memcpy(&v, &u, sizeof v);
  }
  return v;
}
inline double load_scalar(const uint8_t* p, Scalar t, bool big_endian) {
  switch (t) {
    case Scalar::I8: return double(load_order<int8_t>(p, big_endian));
    case Scalar::U8: return double(load_order<uint8_t>(p, big_endian));
    case Scalar::I16: return double(load_order<int16_t>(p, big_endian));
    case Scalar::U16: return double(load_order<uint16_t>(p, big_endian));
    case Scalar::I32: return double(load_order<int32_t>(p, big_endian));
    case Scalar::U32: return double(load_order<uint32_t>(p, big_endian));
    case Scalar::I64: return double(load_order<int64_t>(p, big_endian));
    case Scalar::U64: return double(load_order<uint64_t>(p, big_endian));
    case Scalar::F32: return double(load_order<float>(p, big_endian));
    case Scalar::F64: return load_order<double>(p, big_endian);
  }
  return 0;
}

template <class T>
T load_le(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Parses a whole token as a number (decimal, exponent, inf, nan allowed).
inline bool parse_double(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && !s.empty();
}
inline bool parse_u64(std::string_view s, uint64_t& out) {
  auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && !s.empty();
}

// Splits a line at spaces, tabs and carriage returns.
std::vector<std::string_view> split_ws(std::string_view line);

// Walks the lines of a buffer ('\n' or "\r\n" endings), counting them from 1.
class LineReader {
 public:
  explicit LineReader(std::string_view all) : all_(all) {}
  bool next(std::string_view& line);
  size_t line_no() const { return line_no_; }
  size_t offset() const { return pos_; }  // byte after the last line read

 private:
  std::string_view all_;
  size_t pos_ = 0, line_no_ = 0;
};

inline uint8_t clamp8(double v) {
  if (!(v > 0)) return 0;
  if (v >= 255) return 255;
  return uint8_t(v + 0.5);
}

// Collects points: keeps positions relative to the first point's coordinates
// rounded to whole units, so large coordinates stay precise in float.
class CloudBuilder {
 public:
  CloudBuilder(PointCloud& cloud, bool color, bool intensity)
      : c_(cloud), color_(color), intensity_(intensity) {}
  // Room for n points, advised into 2 MiB pages before their first touch
  // (a 10M-point cloud's 200 MB in 4 KiB pages took 49K page faults, a
  // fifth of a LAS load; see advise_huge_pages).
  void reserve(size_t n) {
    c_.positions.reserve(n);
    if (color_) c_.colors.reserve(n);
    if (intensity_) c_.intensity.reserve(n);
    advise(c_.positions), advise(c_.colors), advise(c_.intensity);
  }
  // False when a coordinate is not finite (the caller reports where).
  bool add(double x, double y, double z) {
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return false;
    if (c_.positions.empty()) c_.offset = {std::round(x), std::round(y), std::round(z)};
    c_.positions.push_back(
        Vec3f{float(x - c_.offset[0]), float(y - c_.offset[1]), float(z - c_.offset[2])});
    return true;
  }
  void color(uint32_t rgb) { c_.colors.push_back(rgb); }
  void intensity(float v) { c_.intensity.push_back(v); }

 private:
  template <class T>
  static void advise(const std::vector<T>& v) {
    if (v.capacity()) advise_huge_pages(v.data(), v.capacity() * sizeof(T));
  }
  PointCloud& c_;
  bool color_, intensity_;
};

// Reads a cloud of n >= 1 points of fixed-size records: the first sets the
// offset (as CloudBuilder takes it), then the rest in parallel into arrays
// sized up front (colors and intensities where `color` and `intensity`).
// `coords(i, x, y, z)` loads point i's world coordinates, `rest(i)` stores
// its other values. Returns the first point with a coordinate that is not
// finite (n if none; where one is, the cloud is to be dropped), as a loop
// point by point would stop at.
template <class Coords, class Rest>
size_t fill_points(PointCloud& cloud, size_t n, bool color, bool intensity, Coords&& coords, Rest&& rest) {
  {
    CloudBuilder first(cloud, color, intensity);
    first.reserve(n);
    double x, y, z;
    coords(size_t(0), x, y, z);
    if (!first.add(x, y, z)) return 0;
  }
  cloud.positions.resize(n);
  if (color) cloud.colors.resize(n);
  if (intensity) cloud.intensity.resize(n);
  const std::array<double, 3> o = cloud.offset;
  rest(size_t(0));
  size_t bad = n;
#pragma omp parallel for schedule(static) reduction(min : bad)
  for (int64_t i = 1; i < int64_t(n); ++i) {
    const size_t k = size_t(i);
    double x, y, z;
    coords(k, x, y, z);
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      bad = std::min(bad, k);
      continue;
    }
    cloud.positions[k] = Vec3f{float(x - o[0]), float(y - o[1]), float(z - o[2])};
    rest(k);
  }
  return bad;
}

// A file's bytes as the readers see them.
struct Bytes {
  const uint8_t* ptr = nullptr;
  size_t len = 0;
  const uint8_t* data() const { return ptr; }
  size_t size() const { return len; }
  std::string_view view() const { return {reinterpret_cast<const char*>(ptr), len}; }
};

// How the readers split their work (fixed sizes, so that a cloud does not
// depend on the thread count). The tests and the fuzzer shrink them, so
// that small files cross the parts' boundaries: the cloud and the errors
// must not change.
struct Parts {
  size_t text_bytes = size_t(4) << 20;  // a text file's parts end at the first newline past this many bytes
  size_t points = 65536;                // a PCD's points counted per part; a LAS's records checked one by one
                                        // for 16-bit colors before the rest in parallel
};

// The readers: `path` names the file in error messages; `bytes` is its
// content. They never read outside `bytes`.
PointCloud read_ply(const std::string& path, const Bytes& bytes);
PointCloud read_pcd(const std::string& path, const Bytes& bytes, const Parts& parts = {});
PointCloud read_las(const std::string& path, const Bytes& bytes, const Parts& parts = {});
PointCloud read_text(const std::string& path, const Bytes& bytes, const Parts& parts = {});
// ssvis::read_cloud_bytes with the given parts.
PointCloud read_cloud_bytes(const std::string& name, const uint8_t* data, size_t size, const Parts& parts);

// LZF decompression (the format of PCD's binary_compressed). False when the
// stream is malformed or does not produce exactly `out_size` bytes.
bool lzf_decompress(const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size);

}  // namespace ssvis::io
