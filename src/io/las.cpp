// LAS reader, versions 1.0 to 1.4, uncompressed, point data formats 0 to 10
// (ASPRS LAS specification 1.4 R15). Coordinates are X * scale + offset.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "io_common.hpp"
#include "ssvis/io.hpp"

namespace ssvis::io {
namespace {

// Minimal record length and the byte offset of RGB (-1: none) per format.
constexpr int kRecordMin[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
constexpr int kRgbOffset[11] = {-1, -1, 20, 28, -1, 28, -1, 30, 30, -1, 30};

}  // namespace

PointCloud read_las(const std::string& path, const Bytes& f, const Parts& parts) {
  const uint8_t* d = f.data();
  const size_t size = f.size();
  if (size < 227) fail_at(path, size, "file too short for a LAS header (227 bytes)");
  if (std::memcmp(d, "LASF", 4) != 0) fail_at(path, 0, "not a LAS file (no 'LASF' signature)");
  const int vmaj = d[24], vmin = d[25];
  if (vmaj != 1 || vmin > 4)
    fail_at(path, 24, "unsupported LAS version " + std::to_string(vmaj) + "." + std::to_string(vmin));
  const uint16_t header_size = load_le<uint16_t>(d + 94);
  const uint32_t data_offset = load_le<uint32_t>(d + 96);
  const uint8_t format_raw = d[104];
  const uint16_t rec_len = load_le<uint16_t>(d + 105);
  uint64_t count = load_le<uint32_t>(d + 107);
  if (header_size < 227 || header_size > size) fail_at(path, 94, "bad header size " + std::to_string(header_size));
  if (format_raw & 0x80) fail_at(path, 104, "LAZ-compressed point data is not supported; decompress it to plain LAS first");
  const int format = format_raw & 0x3f;
  if (format > 10) fail_at(path, 104, "unknown point data format " + std::to_string(format));
  if (rec_len < kRecordMin[format])
    fail_at(path, 105, "point record length " + std::to_string(rec_len) + " is below the " + std::to_string(kRecordMin[format]) + " bytes of format " + std::to_string(format));
  if (vmin >= 4 && header_size >= 375) {
    const uint64_t c14 = load_le<uint64_t>(d + 247);
    if (c14 != 0 || count == 0) count = c14;
  }
  double scale[3], offset[3];
  for (int a = 0; a < 3; ++a) {
    scale[a] = load_le<double>(d + 131 + 8 * a);
    offset[a] = load_le<double>(d + 155 + 8 * a);
    if (!std::isfinite(scale[a]) || scale[a] == 0) fail_at(path, size_t(131 + 8 * a), "bad scale factor");
    if (!std::isfinite(offset[a])) fail_at(path, size_t(155 + 8 * a), "bad offset");
  }
  if (data_offset < header_size || data_offset > size)
    fail_at(path, 96, "offset to point data " + std::to_string(data_offset) + " is outside the file");
  if (count > (size - data_offset) / rec_len)
    fail_at(path, data_offset, "file ends inside the point data: " + std::to_string(count) + " records of " + std::to_string(rec_len) + " bytes need " + std::to_string(count * rec_len) + " bytes, " + std::to_string(size - data_offset) + " remain");

  const int rgb = kRgbOffset[format];
  PointCloud cloud;
  if (count == 0) return cloud;
  const uint8_t* const records = d + data_offset;
  // Colors are 16 bit by the specification, but many writers store 8-bit
  // values; if no channel exceeds 255, use them as they are.
  // (16-bit colors show at once, as a rule: the first records one by one,
  // the rest, if need be, in parallel.)
  bool wide = false;
  if (rgb >= 0) {
    auto wide_at = [&](size_t i) {
      const uint8_t* r = records + i * rec_len + rgb;
      return load_le<uint16_t>(r) > 255 || load_le<uint16_t>(r + 2) > 255 || load_le<uint16_t>(r + 4) > 255;
    };
    const size_t head = size_t(std::min<uint64_t>(count, parts.points));
    for (size_t i = 0; i < head && !wide; ++i) wide = wide_at(i);
    if (!wide) {
#pragma omp parallel for schedule(static) reduction(|| : wide)
      for (int64_t i = int64_t(head); i < int64_t(count); ++i) wide = wide || wide_at(size_t(i));
    }
  }
  auto position = [&](const uint8_t* r, int a) { return load_le<int32_t>(r + 4 * a) * scale[a] + offset[a]; };
  auto color = [&](const uint8_t* r) {
    uint32_t c[3];
    for (int k = 0; k < 3; ++k) {
      const uint16_t v = load_le<uint16_t>(r + rgb + 2 * k);
      c[k] = wide ? uint32_t(v >> 8) : uint32_t(v);
    }
    return pack_rgb(c[0], c[1], c[2]);
  };
  // In parallel; a point that is not finite reported at the first such one.
  const size_t n = size_t(count);
  const size_t bad = fill_points(
      cloud, n, rgb >= 0, true,
      [&](size_t k, double& x, double& y, double& z) {
        const uint8_t* r = records + k * rec_len;
        x = position(r, 0), y = position(r, 1), z = position(r, 2);
      },
      [&](size_t k) {
        const uint8_t* r = records + k * rec_len;
        cloud.intensity[k] = float(load_le<uint16_t>(r + 12));
        if (rgb >= 0) cloud.colors[k] = color(r);
      });
  if (bad < n) fail_at(path, data_offset + bad * rec_len, "point " + std::to_string(bad) + ": coordinate is not finite");
  return cloud;
}

}  // namespace ssvis::io
