// PLY reader and writer (Greg Turk's format: ascii, binary_little_endian,
// binary_big_endian). Only the "vertex" element is read; other elements and
// properties are skipped.
#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <optional>
#include <vector>

#include "io_common.hpp"
#include "ssvis/io.hpp"

namespace ssvis::io {
namespace {

std::optional<Scalar> ply_type(std::string_view s) {
  if (s == "char" || s == "int8") return Scalar::I8;
  if (s == "uchar" || s == "uint8") return Scalar::U8;
  if (s == "short" || s == "int16") return Scalar::I16;
  if (s == "ushort" || s == "uint16") return Scalar::U16;
  if (s == "int" || s == "int32") return Scalar::I32;
  if (s == "uint" || s == "uint32") return Scalar::U32;
  if (s == "float" || s == "float32") return Scalar::F32;
  if (s == "double" || s == "float64") return Scalar::F64;
  return std::nullopt;
}

struct Property {
  std::string name;
  Scalar type = Scalar::F32;
  bool list = false;
  Scalar count_type = Scalar::U8;
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> props;
  bool fixed() const {
    for (auto& p : props)
      if (p.list) return false;
    return true;
  }
  size_t stride() const {
    size_t s = 0;
    for (auto& p : props) s += size_t(scalar_size(p.type));
    return s;
  }
};

// Indices of the vertex properties ssvis reads; -1 when absent.
struct VertexLayout {
  int x = -1, y = -1, z = -1, r = -1, g = -1, b = -1, i = -1;
};

VertexLayout find_layout(const Element& v) {
  VertexLayout L;
  for (int k = 0; k < int(v.props.size()); ++k) {
    const std::string& n = v.props[size_t(k)].name;
    if (v.props[size_t(k)].list) continue;
    if (n == "x") L.x = k;
    else if (n == "y") L.y = k;
    else if (n == "z") L.z = k;
    else if (n == "red" || n == "r" || n == "diffuse_red") L.r = k;
    else if (n == "green" || n == "g" || n == "diffuse_green") L.g = k;
    else if (n == "blue" || n == "b" || n == "diffuse_blue") L.b = k;
    else if (n == "intensity" || n == "scalar_intensity" || n == "scalar_Intensity") L.i = k;
  }
  return L;
}

uint8_t color_value(double v, Scalar t) {
  switch (t) {
    case Scalar::U16: return clamp8(v / 257.0);
    case Scalar::F32: case Scalar::F64: return clamp8(v * 255.0);
    default: return clamp8(v);
  }
}

}  // namespace

PointCloud read_ply(const std::string& path, const Bytes& f) {
  const std::string_view all = f.view();
  // ---- header
  LineReader lines(all);
  auto next_line = [&](std::string_view& l) { return lines.next(l); };

  std::string_view line;
  if (!next_line(line) || line != "ply") fail_at(path, 0, "not a PLY file (no 'ply' magic)");
  enum { Ascii, LE, BE } format = Ascii;
  bool have_format = false, ended = false;
  std::vector<Element> elements;
  while (next_line(line)) {
    if (lines.offset() > (1u << 20)) fail_line(path, lines.line_no(), "PLY header longer than 1 MiB");
    auto tok = split_ws(line);
    if (tok.empty()) continue;
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "end_header") {
      ended = true;
      break;
    }
    if (tok[0] == "format") {
      if (tok.size() != 3) fail_line(path, lines.line_no(), "bad format line");
      if (tok[1] == "ascii") format = Ascii;
      else if (tok[1] == "binary_little_endian") format = LE;
      else if (tok[1] == "binary_big_endian") format = BE;
      else fail_line(path, lines.line_no(), "unknown PLY format '" + std::string(tok[1]) + "'");
      have_format = true;
    } else if (tok[0] == "element") {
      uint64_t n;
      if (tok.size() != 3 || !parse_u64(tok[2], n))
        fail_line(path, lines.line_no(), "bad element line (expected: element NAME COUNT)");
      elements.push_back(Element{std::string(tok[1]), n, {}});
    } else if (tok[0] == "property") {
      if (elements.empty()) fail_line(path, lines.line_no(), "property before any element");
      Property p;
      if (tok.size() == 5 && tok[1] == "list") {
        auto ct = ply_type(tok[2]), it = ply_type(tok[3]);
        if (!ct || !it) fail_line(path, lines.line_no(), "unknown property type in list");
        if (*ct == Scalar::F32 || *ct == Scalar::F64)
          fail_line(path, lines.line_no(), "list count type must be an integer");
        p.list = true, p.count_type = *ct, p.type = *it, p.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        auto t = ply_type(tok[1]);
        if (!t) fail_line(path, lines.line_no(), "unknown property type '" + std::string(tok[1]) + "'");
        p.type = *t, p.name = std::string(tok[2]);
      } else {
        fail_line(path, lines.line_no(), "bad property line");
      }
      elements.back().props.push_back(p);
    } else {
      fail_line(path, lines.line_no(), "unknown header keyword '" + std::string(tok[0]) + "'");
    }
  }
  if (!ended) fail_at(path, all.size(), "PLY header has no end_header");
  if (!have_format) fail_input(path + ": PLY header has no format line");
  int vi = -1;
  for (int k = 0; k < int(elements.size()); ++k)
    if (elements[size_t(k)].name == "vertex") vi = k;
  if (vi < 0) fail_input(path + ": PLY has no vertex element");
  const Element& vert = elements[size_t(vi)];
  const VertexLayout L = find_layout(vert);
  if (L.x < 0 || L.y < 0 || L.z < 0)
    fail_input(path + ": PLY vertex element lacks x, y or z");
  const bool has_rgb = L.r >= 0 && L.g >= 0 && L.b >= 0;
  const bool has_int = L.i >= 0;

  PointCloud cloud;
  CloudBuilder out(cloud, has_rgb, has_int);
  // A vertex's color (where has_rgb), `value(k)` giving its property k.
  const Scalar tr = has_rgb ? vert.props[size_t(L.r)].type : Scalar::U8,
               tg = has_rgb ? vert.props[size_t(L.g)].type : Scalar::U8,
               tb = has_rgb ? vert.props[size_t(L.b)].type : Scalar::U8;
  auto color_of = [&](auto&& value) {
    return pack_rgb(color_value(value(L.r), tr), color_value(value(L.g), tg), color_value(value(L.b), tb));
  };
  // Adds one vertex, `value(k)` giving its property k; false when a
  // coordinate is not finite.
  auto emit = [&](auto&& value) {
    if (!out.add(value(L.x), value(L.y), value(L.z))) return false;
    if (has_rgb) out.color(color_of(value));
    if (has_int) out.intensity(float(value(L.i)));
    return true;
  };
  auto from_vals = [](const std::vector<double>& v) { return [&v](int k) { return v[size_t(k)]; }; };
  const size_t data_start = lines.offset();

  if (format == Ascii) {
    // Skip the lines of the elements before the vertex element (one line per
    // item, as every writer does), then read tokens.
    for (int k = 0; k < vi; ++k)
      for (uint64_t n = 0; n < elements[size_t(k)].count; ++n)
        if (!next_line(line)) fail_line(path, lines.line_no(), "file ends inside element '" + elements[size_t(k)].name + "'");
    if (vert.count > all.size() / 2 + 1)
      fail_input(path + ": vertex count " + std::to_string(vert.count) + " cannot fit in the file");
    out.reserve(size_t(vert.count));
    std::vector<double> vals(vert.props.size());
    for (uint64_t n = 0; n < vert.count; ++n) {
      if (!next_line(line)) fail_line(path, lines.line_no() + 1, "file ends after " + std::to_string(n) + " of " + std::to_string(vert.count) + " vertices");
      auto tok = split_ws(line);
      size_t t = 0;
      for (size_t k = 0; k < vert.props.size(); ++k) {
        const Property& p = vert.props[k];
        if (p.list) {
          uint64_t cnt;
          if (t >= tok.size() || !parse_u64(tok[t], cnt)) fail_line(path, lines.line_no(), "bad list count for '" + p.name + "'");
          t += 1 + cnt;
          if (t > tok.size()) fail_line(path, lines.line_no(), "list '" + p.name + "' runs past the line");
          continue;
        }
        if (t >= tok.size()) fail_line(path, lines.line_no(), "too few values (expected " + std::to_string(vert.props.size()) + ")");
        if (!parse_double(tok[t], vals[k])) fail_line(path, lines.line_no(), std::string("'").append(tok[t]) + "' is not a number");
        ++t;
      }
      if (t != tok.size()) fail_line(path, lines.line_no(), "too many values on the line");
      if (!emit(from_vals(vals))) fail_line(path, lines.line_no(), "coordinate is not finite");
    }
    return cloud;
  }

  // ---- binary
  const bool be = format == BE;
  const uint8_t* d = f.data();
  const size_t size = f.size();
  size_t p = data_start;
  auto skip_element = [&](const Element& e) {
    if (e.fixed()) {
      const size_t s = e.stride();
      if (s && e.count > (size - p) / s)
        fail_at(path, p, "file ends inside element '" + e.name + "' (" + std::to_string(e.count) + " items of " + std::to_string(s) + " bytes)");
      p += size_t(e.count) * s;
      return;
    }
    for (uint64_t n = 0; n < e.count; ++n)
      for (const Property& pr : e.props) {
        size_t s = size_t(scalar_size(pr.type));
        if (pr.list) {
          const size_t cs = size_t(scalar_size(pr.count_type));
          if (p + cs > size) fail_at(path, p, "file ends inside element '" + e.name + "'");
          const double cnt = load_scalar(d + p, pr.count_type, be);
          p += cs;
          if (cnt < 0) fail_at(path, p - cs, "negative list count");
          if (size_t(cnt) > (size - p) / s) fail_at(path, p, "file ends inside element '" + e.name + "'");
          p += size_t(cnt) * s;
        } else {
          if (p + s > size) fail_at(path, p, "file ends inside element '" + e.name + "'");
          p += s;
        }
      }
  };
  for (int k = 0; k < vi; ++k) skip_element(elements[size_t(k)]);

  if (vert.fixed()) {
    const size_t stride = vert.stride();
    if (vert.count > (size - p) / std::max<size_t>(1, stride))
      fail_at(path, p, "file ends inside the vertex data: " + std::to_string(vert.count) + " vertices of " + std::to_string(stride) + " bytes need " + std::to_string(vert.count * stride) + " bytes, " + std::to_string(size - p) + " remain");
    std::vector<size_t> off(vert.props.size());
    for (size_t k = 0, o = 0; k < vert.props.size(); ++k) off[k] = o, o += size_t(scalar_size(vert.props[k].type));
    auto get = [&](const uint8_t* rec, int k) { return load_scalar(rec + off[size_t(k)], vert.props[size_t(k)].type, be); };
    // The vertices in parallel (what emit does, vertex by vertex: 10M of
    // them took 0.5 s of one core; see fill_points).
    const size_t count = size_t(vert.count);
    if (count == 0) return cloud;
    const uint8_t* const v0 = d + p;
    const size_t bad = fill_points(
        cloud, count, has_rgb, has_int,
        [&](size_t n, double& x, double& y, double& z) {
          const uint8_t* rec = v0 + n * stride;
          x = get(rec, L.x), y = get(rec, L.y), z = get(rec, L.z);
        },
        [&](size_t n) {
          const uint8_t* rec = v0 + n * stride;
          if (has_rgb) cloud.colors[n] = color_of([&](int k) { return get(rec, k); });
          if (has_int) cloud.intensity[n] = float(get(rec, L.i));
        });
    if (bad < count)
      fail_at(path, p + bad * stride, "vertex " + std::to_string(bad) + ": coordinate is not finite");
    return cloud;
  }

  // Vertices with list properties: walk them one by one.
  std::vector<double> vals(vert.props.size());
  out.reserve(size_t(std::min<uint64_t>(vert.count, size - p)));
  for (uint64_t n = 0; n < vert.count; ++n) {
    const size_t rec = p;
    for (size_t k = 0; k < vert.props.size(); ++k) {
      const Property& pr = vert.props[k];
      const size_t s = size_t(scalar_size(pr.type));
      if (pr.list) {
        const size_t cs = size_t(scalar_size(pr.count_type));
        if (p + cs > size) fail_at(path, p, "file ends inside vertex " + std::to_string(n));
        const double cnt = load_scalar(d + p, pr.count_type, be);
        p += cs;
        if (cnt < 0 || size_t(cnt) > (size - p) / s) fail_at(path, p, "file ends inside vertex " + std::to_string(n));
        p += size_t(cnt) * s;
      } else {
        if (p + s > size) fail_at(path, p, "file ends inside vertex " + std::to_string(n));
        vals[k] = load_scalar(d + p, pr.type, be);
        p += s;
      }
    }
    if (!emit(from_vals(vals)))
      fail_at(path, rec, "vertex " + std::to_string(n) + ": coordinate is not finite");
  }
  return cloud;
}

}  // namespace ssvis::io

namespace ssvis {

void write_ply(const std::string& path, const PointCloud& c) {
  std::ofstream f(path, std::ios::binary);
  if (!f) fail_output(path + ": cannot create file");
  f << "ply\nformat binary_little_endian 1.0\ncomment written by ssvis\n"
    << "element vertex " << c.size() << "\n"
    << "property double x\nproperty double y\nproperty double z\n";
  if (c.has_color()) f << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (c.has_intensity()) f << "property float intensity\n";
  f << "end_header\n";
  std::vector<uint8_t> buf;
  const size_t rec = 24 + (c.has_color() ? 3 : 0) + (c.has_intensity() ? 4 : 0);
  const size_t chunk = 65536;
  buf.resize(rec * chunk);
  for (size_t s = 0; s < c.size(); s += chunk) {
    const size_t n = std::min(chunk, c.size() - s);
    uint8_t* o = buf.data();
    for (size_t i = s; i < s + n; ++i) {
      const Vec3f p = c.positions[i];
      const double xyz[3] = {c.offset[0] + p.x, c.offset[1] + p.y, c.offset[2] + p.z};
      std::memcpy(o, xyz, 24), o += 24;
      if (c.has_color()) {
        const uint32_t k = c.colors[i];
        *o++ = red(k), *o++ = green(k), *o++ = blue(k);
      }
      if (c.has_intensity()) std::memcpy(o, &c.intensity[i], 4), o += 4;
    }
    f.write(reinterpret_cast<const char*>(buf.data()), std::streamsize(o - buf.data()));
  }
  f.flush();
  if (!f) fail_output(path + ": write failed");
}

}  // namespace ssvis
