// PCD reader (the Point Cloud Library's format, v0.7 and older): DATA ascii,
// binary (records of all fields), binary_compressed (LZF over the fields laid
// out one after another).
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "io_common.hpp"
#include "ssvis/io.hpp"

namespace ssvis::io {
namespace {

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  Scalar scalar = Scalar::F32;
};

bool to_scalar(char type, int size, Scalar& s) {
  if (type == 'F' && size == 4) return s = Scalar::F32, true;
  if (type == 'F' && size == 8) return s = Scalar::F64, true;
  if (type == 'I' && size == 1) return s = Scalar::I8, true;
  if (type == 'I' && size == 2) return s = Scalar::I16, true;
  if (type == 'I' && size == 4) return s = Scalar::I32, true;
  if (type == 'I' && size == 8) return s = Scalar::I64, true;
  if (type == 'U' && size == 1) return s = Scalar::U8, true;
  if (type == 'U' && size == 2) return s = Scalar::U16, true;
  if (type == 'U' && size == 4) return s = Scalar::U32, true;
  if (type == 'U' && size == 8) return s = Scalar::U64, true;
  return false;
}

// Packed rgb/rgba: 0x(AA)RRGGBB in the bits of a 4-byte field.
uint32_t unpack_rgb(uint32_t bits) {
  return pack_rgb((bits >> 16) & 0xff, (bits >> 8) & 0xff, bits & 0xff);
}

// The points of binary PCD data in parallel, in order, points with a NaN
// coordinate skipped (organized clouds): `xyz(i, x, y, z)` loads point i's
// coordinates, `rgb(i)` its packed color bits, `inten(i)` its intensity.
// Counted in fixed parts of `part` points (at least 1) first (they follow
// from n alone, so the cloud does not depend on the thread count), then
// written at their offsets.
// Returns the first point with an infinite coordinate (n if none), as the
// one-by-one loop stopped at.
template <class Xyz, class Rgb, class Inten>
size_t fill_kept(PointCloud& cloud, size_t n, size_t part, bool color, bool intensity, Xyz&& xyz, Rgb&& rgb,
                 Inten&& inten) {
  part = std::max<size_t>(1, part);
  const size_t parts = (n + part - 1) / part;
  std::vector<size_t> kept(parts + 1, 0);
  auto state = [&](size_t i, double& x, double& y, double& z) {  // 0 skip, 1 keep, 2 bad
    xyz(i, x, y, z);
    if (std::isnan(x) || std::isnan(y) || std::isnan(z)) return 0;
    return std::isfinite(x) && std::isfinite(y) && std::isfinite(z) ? 1 : 2;
  };
  size_t bad = n;
#pragma omp parallel for schedule(static) reduction(min : bad)
  for (int64_t q = 0; q < int64_t(parts); ++q) {
    size_t count = 0;
    for (size_t i = size_t(q) * part, e = std::min(n, i + part); i < e; ++i) {
      double x, y, z;
      const int st = state(i, x, y, z);
      count += st == 1;
      if (st == 2) bad = std::min(bad, i);
    }
    kept[size_t(q) + 1] = count;
  }
  if (bad < n) return bad;
  for (size_t q = 0; q < parts; ++q) kept[q + 1] += kept[q];
  const size_t total = kept[parts];
  if (total == 0) return n;
  // The first point sets the offset (as CloudBuilder takes it).
  CloudBuilder out(cloud, color, intensity);
  out.reserve(total);
  for (size_t i = 0; i < n; ++i) {
    double x, y, z;
    if (state(i, x, y, z) == 1) {
      out.add(x, y, z);
      break;
    }
  }
  cloud.positions.resize(total);
  if (color) cloud.colors.resize(total);
  if (intensity) cloud.intensity.resize(total);
  const std::array<double, 3> o = cloud.offset;
#pragma omp parallel for schedule(static)
  for (int64_t q = 0; q < int64_t(parts); ++q) {
    size_t at = kept[size_t(q)];
    for (size_t i = size_t(q) * part, e = std::min(n, i + part); i < e; ++i) {
      double x, y, z;
      if (state(i, x, y, z) != 1) continue;
      cloud.positions[at] = Vec3f{float(x - o[0]), float(y - o[1]), float(z - o[2])};
      if (color) cloud.colors[at] = unpack_rgb(rgb(i));
      if (intensity) cloud.intensity[at] = float(inten(i));
      ++at;
    }
  }
  return n;
}

}  // namespace

PointCloud read_pcd(const std::string& path, const Bytes& f, const Parts& parts) {
  const std::string_view all = f.view();
  LineReader lines(all);
  std::string_view line;
  auto next_line = [&]() { return lines.next(line); };

  std::vector<Field> fields;
  bool have_size = false, have_type = false, have_count = false;
  uint64_t width = 0, height = 1, points = 0;
  bool have_points = false, have_width = false;
  std::string data;
  while (next_line()) {
    if (lines.offset() > (1u << 20)) fail_line(path, lines.line_no(), "PCD header longer than 1 MiB");
    auto tok = split_ws(line);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string_view key = tok[0];
    if (key == "VERSION") continue;
    if (key == "FIELDS" || key == "COLUMNS") {
      fields.clear();
      for (size_t i = 1; i < tok.size(); ++i) fields.push_back(Field{std::string(tok[i])});
    } else if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
      if (tok.size() != fields.size() + 1)
        fail_line(path, lines.line_no(), std::string(key) + " has " + std::to_string(tok.size() - 1) + " entries for " + std::to_string(fields.size()) + " fields");
      for (size_t i = 0; i < fields.size(); ++i) {
        uint64_t v = 0;
        if (key == "TYPE") {
          if (tok[i + 1].size() != 1 || std::string_view("FIU").find(tok[i + 1][0]) == std::string_view::npos)
            fail_line(path, lines.line_no(), "unknown TYPE '" + std::string(tok[i + 1]) + "'");
          fields[i].type = tok[i + 1][0];
        } else {
          if (!parse_u64(tok[i + 1], v) || v == 0 || v > 1024)
            fail_line(path, lines.line_no(), "bad " + std::string(key) + " '" + std::string(tok[i + 1]) + "'");
          (key == "SIZE" ? fields[i].size : fields[i].count) = int(v);
        }
      }
      (key == "SIZE" ? have_size : key == "TYPE" ? have_type : have_count) = true;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      uint64_t v;
      if (tok.size() != 2 || !parse_u64(tok[1], v)) fail_line(path, lines.line_no(), "bad " + std::string(key));
      if (key == "WIDTH") width = v, have_width = true;
      else if (key == "HEIGHT") height = v;
      else points = v, have_points = true;
    } else if (key == "VIEWPOINT") {
      continue;
    } else if (key == "DATA") {
      if (tok.size() != 2) fail_line(path, lines.line_no(), "bad DATA line");
      data = std::string(tok[1]);
      break;
    } else {
      fail_line(path, lines.line_no(), "unknown header keyword '" + std::string(key) + "'");
    }
  }
  if (data.empty()) fail_input(path + ": PCD header has no DATA line");
  if (fields.empty() || !have_size || !have_type)
    fail_input(path + ": PCD header lacks FIELDS, SIZE or TYPE");
  (void)have_count;
  if (!have_points) {
    if (!have_width) fail_input(path + ": PCD header lacks POINTS and WIDTH");
    points = width * height;
  }
  if (have_width && width * height != points)
    fail_input(path + ": PCD WIDTH x HEIGHT (" + std::to_string(width * height) + ") differs from POINTS (" + std::to_string(points) + ")");
  int fx = -1, fy = -1, fz = -1, frgb = -1, fint = -1;
  size_t rec = 0;
  std::vector<size_t> off(fields.size());
  for (size_t i = 0; i < fields.size(); ++i) {
    Field& fd = fields[i];
    if (!to_scalar(fd.type, fd.size, fd.scalar))
      fail_input(path + ": field '" + fd.name + "' has unsupported TYPE " + fd.type + " SIZE " + std::to_string(fd.size));
    off[i] = rec;
    rec += size_t(fd.size) * size_t(fd.count);
    const int k = int(i);
    if (fd.name == "x") fx = k;
    else if (fd.name == "y") fy = k;
    else if (fd.name == "z") fz = k;
    else if ((fd.name == "rgb" || fd.name == "rgba") && fd.size == 4) frgb = k;
    else if (fd.name == "intensity") fint = k;
  }
  if (fx < 0 || fy < 0 || fz < 0) fail_input(path + ": PCD has no x, y, z fields");

  PointCloud cloud;
  CloudBuilder out(cloud, frgb >= 0, fint >= 0);
  const uint8_t* d = f.data();
  const size_t size = f.size();
  // Adds one point; NaN coordinates (organized clouds) skip it.
  auto emit = [&](double x, double y, double z, uint32_t rgb_bits, double inten, auto&& where) {
    if (std::isnan(x) || std::isnan(y) || std::isnan(z)) return;
    if (!out.add(x, y, z)) where("coordinate is infinite");
    if (frgb >= 0) out.color(unpack_rgb(rgb_bits));
    if (fint >= 0) out.intensity(float(inten));
  };

  if (data == "ascii") {
    if (points > size) fail_input(path + ": POINTS " + std::to_string(points) + " cannot fit in the file");
    out.reserve(size_t(points));
    size_t ntok = 0;
    for (auto& fd : fields) ntok += size_t(fd.count);
    std::vector<double> vals(fields.size());
    uint32_t rgb_bits = 0;
    for (uint64_t n = 0; n < points; ++n) {
      do {
        if (!next_line()) fail_line(path, lines.line_no() + 1, "file ends after " + std::to_string(n) + " of " + std::to_string(points) + " points");
      } while (split_ws(line).empty());
      auto tok = split_ws(line);
      if (tok.size() != ntok) fail_line(path, lines.line_no(), "expected " + std::to_string(ntok) + " values, found " + std::to_string(tok.size()));
      size_t t = 0;
      for (size_t i = 0; i < fields.size(); ++i) {
        std::string_view s = tok[t];
        if (int(i) == frgb) {
          // Packed color written as a float (PCL) or an integer.
          double v;
          uint64_t u;
          if (parse_u64(s, u) && fields[i].type != 'F') rgb_bits = uint32_t(u);
          else if (parse_double(s, v)) rgb_bits = std::bit_cast<uint32_t>(float(v));
          else fail_line(path, lines.line_no(), std::string("'").append(s) + "' is not a number");
        } else if (!parse_double(s, vals[i]) && !(s == "nan" || s == "NaN")) {
          fail_line(path, lines.line_no(), std::string("'").append(s) + "' is not a number");
        }
        if (s == "nan" || s == "NaN") vals[i] = NAN;
        t += size_t(fields[i].count);
      }
      emit(vals[size_t(fx)], vals[size_t(fy)], vals[size_t(fz)], rgb_bits, fint >= 0 ? vals[size_t(fint)] : 0,
           [&](const std::string& m) { fail_line(path, lines.line_no(), m); });
    }
    return cloud;
  }

  const size_t data_start = lines.offset();
  if (data == "binary") {
    if (rec == 0 || points > (size - data_start) / rec)
      fail_at(path, data_start, "file ends inside the point data: " + std::to_string(points) + " points of " + std::to_string(rec) + " bytes need " + std::to_string(points * rec) + " bytes, " + std::to_string(size - data_start) + " remain");
    const uint8_t* const r0 = d + data_start;
    auto get = [&](size_t n, int k) { return load_scalar(r0 + n * rec + off[size_t(k)], fields[size_t(k)].scalar, false); };
    const size_t n = size_t(points);
    const size_t bad = fill_kept(
        cloud, n, parts.points, frgb >= 0, fint >= 0,
        [&](size_t i, double& x, double& y, double& z) { x = get(i, fx), y = get(i, fy), z = get(i, fz); },
        [&](size_t i) { return load_le<uint32_t>(r0 + i * rec + off[size_t(frgb)]); },
        [&](size_t i) { return get(i, fint); });
    if (bad < n) fail_at(path, data_start + bad * rec, "point " + std::to_string(bad) + ": coordinate is infinite");
    return cloud;
  }

  if (data == "binary_compressed") {
    if (size - data_start < 8) fail_at(path, data_start, "file ends before the compressed sizes");
    const uint32_t csize = load_le<uint32_t>(d + data_start);
    const uint32_t usize = load_le<uint32_t>(d + data_start + 4);
    if (csize > size - data_start - 8)
      fail_at(path, data_start, "compressed size " + std::to_string(csize) + " runs past the end of the file");
    if (points > UINT32_MAX || uint64_t(usize) != points * rec)
      fail_at(path, data_start + 4, "uncompressed size " + std::to_string(usize) + " differs from POINTS x record size (" + std::to_string(points * rec) + ")");
    std::vector<uint8_t> buf(usize);
    if (!lzf_decompress(d + data_start + 8, csize, buf.data(), buf.size()))
      fail_at(path, data_start + 8, "corrupt LZF data");
    // Fields one after another: field i starts at points * off[i].
    const size_t n = size_t(points);
    auto at = [&](size_t i, int k) { return buf.data() + n * off[size_t(k)] + i * size_t(fields[size_t(k)].size * fields[size_t(k)].count); };
    auto get = [&](size_t i, int k) { return load_scalar(at(i, k), fields[size_t(k)].scalar, false); };
    const size_t bad = fill_kept(
        cloud, n, parts.points, frgb >= 0, fint >= 0,
        [&](size_t i, double& x, double& y, double& z) { x = get(i, fx), y = get(i, fy), z = get(i, fz); },
        [&](size_t i) { return load_le<uint32_t>(at(i, frgb)); },
        [&](size_t i) { return get(i, fint); });
    if (bad < n) fail_input(path + ": point " + std::to_string(bad) + ": coordinate is infinite");
    return cloud;
  }
  fail_line(path, lines.line_no(), "unknown DATA type '" + data + "'");
}

}  // namespace ssvis::io
