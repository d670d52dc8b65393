// Text point clouds (.xyz .txt .pts .csv): one point a line.
//
// Columns without a header: 3 = x y z; 4 = x y z intensity; 6 = x y z r g b;
// 7 = x y z intensity r g b (Leica PTS); any other count >= 3 = x y z and the
// rest ignored. A header line naming the columns (x, y, z, r/red, g/green,
// b/blue, i/intensity, any case; after "//" or not; comma-separated names
// keep their empty fields, as pandas' unnamed index column) chooses them
// instead. Lines before the first data line that are not data (headers, the
// PTS count) are skipped; blank and '#' or '//' lines are skipped anywhere.
// Values are separated by spaces, tabs, commas and semicolons, except that
// commas are decimal marks where the first data line has a semicolon (see
// is_sep). Colors are 0..255, or 0..1 when no color value in the file
// exceeds 1.
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "io_common.hpp"
#include "ssvis/io.hpp"

namespace ssvis::io {
namespace {

// Values are separated by spaces, tabs, commas and semicolons; in a file
// whose first data line has a semicolon, a comma is the decimal mark
// instead ("1,5;2,5;3,5", as spreadsheets write in many locales), so
// `decimal_comma` leaves commas in the values.
bool is_sep(char c, bool decimal_comma) {
  return c == ' ' || c == '\t' || c == ';' || c == '\r' || (c == ',' && !decimal_comma);
}

void split(std::string_view line, std::vector<std::string_view>& out, bool decimal_comma = false) {
  out.clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_sep(line[i], decimal_comma)) ++i;
    size_t j = i;
    while (j < line.size() && !is_sep(line[j], decimal_comma)) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
}

// A value, its decimal mark a comma where `decimal_comma` (then "1,5" is 1.5
// and "1,5,0" no number).
bool parse_value(std::string_view s, bool decimal_comma, double& out) {
  if (!decimal_comma || s.find(',') == std::string_view::npos) return parse_double(s, out);
  std::string dot(s);
  std::replace(dot.begin(), dot.end(), ',', '.');
  return parse_double(dot, out);
}

std::string lower(std::string_view s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
  std::string o;
  o.reserve(s.size());
  for (char c : s) o.push_back(char(std::tolower(static_cast<unsigned char>(c))));
  return o;
}

struct Columns {
  int x = 0, y = 1, z = 2, r = -1, g = -1, b = -1, i = -1;
};

// A header line's names: where it has commas or semicolons, the fields
// between single ones, spaces trimmed, empty ones kept (",x,y,z" is the
// header of an unnamed first column, as pandas writes an index: x is column
// 1); else the words between spaces and tabs.
void header_fields(std::string_view line, std::vector<std::string_view>& out) {
  if (line.find_first_of(",;") == std::string_view::npos) {
    split(line, out);
    return;
  }
  out.clear();
  for (size_t i = 0;;) {
    const size_t j = line.find_first_of(",;", i);
    std::string_view f = line.substr(i, j == std::string_view::npos ? std::string_view::npos : j - i);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r')) f.remove_suffix(1);
    out.push_back(f);
    if (j == std::string_view::npos) break;
    i = j + 1;
  }
}

// The columns a header line names, into c; false (c unchanged) where it
// names no x, y and z.
bool columns_from_header(std::string_view line, Columns& c) {
  // A leading "//" marks the line ("//X,Y,Z", "// X Y Z"): it names no column.
  const size_t start = line.find_first_not_of(" \t");
  if (start != std::string_view::npos && line.substr(start, 2) == "//") line.remove_prefix(start + 2);
  std::vector<std::string_view> tok;
  header_fields(line, tok);
  Columns h{-1, -1, -1, -1, -1, -1, -1};
  for (int k = 0; k < int(tok.size()); ++k) {
    const std::string n = lower(tok[size_t(k)]);
    if (n == "x") h.x = k;
    else if (n == "y") h.y = k;
    else if (n == "z") h.z = k;
    else if (n == "r" || n == "red") h.r = k;
    else if (n == "g" || n == "green") h.g = k;
    else if (n == "b" || n == "blue") h.b = k;
    else if (n == "i" || n == "intensity" || n == "scalar_intensity") h.i = k;
  }
  if (h.x < 0 || h.y < 0 || h.z < 0) return false;
  if (h.r < 0 || h.g < 0 || h.b < 0) h.r = h.g = h.b = -1;
  c = h;
  return true;
}

}  // namespace

namespace {

// One data line's values (after the first: ncols and the columns known).
enum class Line { Skip, Point, Bad };
Line data_line(std::string_view line, size_t ncols, bool decimal_comma, std::vector<std::string_view>& tok,
               double v[64], std::string& why) {
  split(line, tok, decimal_comma);
  if (tok.empty() || tok[0].substr(0, 1) == "#") return Line::Skip;
  if (tok.size() != ncols) {
    why = std::string("expected ") + std::to_string(ncols) + " values, found " + std::to_string(tok.size());
    return Line::Bad;
  }
  for (size_t k = 0; k < tok.size(); ++k)
    if (!parse_value(tok[k], decimal_comma, v[k])) {
      why = std::string("'").append(tok[k]) + "' is not a number";
      return Line::Bad;
    }
  return Line::Point;
}

// The points of a run of whole lines, parsed on their own (see read_text).
struct Part {
  std::vector<Vec3f> positions;
  std::vector<float> intensity, rgb;  // rgb: raw values, three a point
  float rgb_max = 0;
  size_t lines = 0;  // lines read (up to and with the bad one)
  bool bad = false;
  std::string why;
};

void parse_part(std::string_view text, size_t ncols, bool decimal_comma, const Columns& col,
                const std::array<double, 3>& offset, Part& out) {
  std::vector<std::string_view> tok;
  double v[64];
  // A rough count from the text's length, to reserve once.
  const size_t guess = text.size() / 24 + 1;
  out.positions.reserve(guess);
  if (col.i >= 0) out.intensity.reserve(guess);
  if (col.r >= 0) out.rgb.reserve(3 * guess);
  for (size_t pos = 0; pos < text.size();) {
    size_t e = text.find('\n', pos);
    if (e == std::string_view::npos) e = text.size();
    const std::string_view line = text.substr(pos, e - pos);
    pos = e + 1;
    ++out.lines;
    const Line kind = data_line(line, ncols, decimal_comma, tok, v, out.why);
    if (kind == Line::Skip) continue;
    if (kind == Line::Bad) {
      out.bad = true;
      return;
    }
    if (!std::isfinite(v[col.x]) || !std::isfinite(v[col.y]) || !std::isfinite(v[col.z])) {
      out.bad = true, out.why = "coordinate is not finite";
      return;
    }
    out.positions.push_back(Vec3f{float(v[col.x] - offset[0]), float(v[col.y] - offset[1]), float(v[col.z] - offset[2])});
    if (col.i >= 0) out.intensity.push_back(float(v[col.i]));
    if (col.r >= 0)
      for (int c : {col.r, col.g, col.b}) {
        if (!std::isfinite(v[c]) || v[c] < 0) {
          out.bad = true, out.why = "color value is negative or not finite";
          out.positions.pop_back();
          return;
        }
        out.rgb.push_back(float(v[c]));
        out.rgb_max = std::max(out.rgb_max, float(v[c]));
      }
  }
}

}  // namespace

// The lines up to and with the first data line one by one (headers and the
// columns); the rest in parts of whole lines (about 4 MiB: Parts), parsed in
// parallel and joined in order (the parts follow from the file alone, so
// the cloud is the same for any thread count; an error names the first bad
// line, as reading line by line did). 2M points of x y z r g b (69 MB):
// 0.50-0.54 -> 0.29-0.33 s (docs/performance.md, twentieth round).
PointCloud read_text(const std::string& path, const Bytes& f, const Parts& parts_of) {
  std::string_view all = f.view();
  // A UTF-8 byte order mark (as spreadsheets write) is not part of the first
  // line: left on, it hid the first point ("\xef\xbb\xbf1,2,3" is no number)
  // or the header's first name.
  if (all.substr(0, 3) == "\xef\xbb\xbf") all.remove_prefix(3);
  std::vector<std::string_view> tok;
  Columns col;
  bool have_header = false;
  size_t ncols = 0;
  bool decimal_comma = false;  // (see is_sep)
  PointCloud cloud;
  size_t pos = 0, line_no = 0, first = 0;  // first: where the first data line starts
  double v[64];
  bool started = false;
  while (pos < all.size() && !started) {
    size_t e = all.find('\n', pos);
    if (e == std::string_view::npos) e = all.size();
    std::string_view line = all.substr(pos, e - pos);
    first = pos;
    pos = e + 1;
    ++line_no;
    // (A data line with a semicolon makes commas decimal marks: see is_sep.)
    const bool semicolons = line.find(';') != std::string_view::npos;
    split(line, tok, semicolons);
    if (tok.empty() || tok[0].substr(0, 1) == "#") continue;
    if (tok[0].substr(0, 2) == "//") {  // a comment, or a header that names the columns after "//"
      if (columns_from_header(line, col)) have_header = true;
      continue;
    }
    const size_t n = std::min<size_t>(tok.size(), 64);
    bool numeric = tok.size() >= 3 && tok.size() <= 64;
    for (size_t k = 0; k < n && numeric; ++k) numeric = parse_value(tok[k], semicolons, v[k]);
    if (!numeric) {
      have_header = columns_from_header(line, col);
      if (!have_header) col = Columns{};
      continue;
    }
    started = true;
    decimal_comma = semicolons;
    ncols = tok.size();
    if (!have_header) {
      if (ncols == 4 || ncols == 7) col.i = 3;
      if (ncols == 6) col.r = 3, col.g = 4, col.b = 5;
      if (ncols == 7) col.r = 4, col.g = 5, col.b = 6;
    }
    const int maxc = std::max({col.x, col.y, col.z, col.r, col.g, col.b, col.i});
    if (maxc >= int(ncols))
      fail_line(path, line_no, std::string("the header names ") + std::to_string(maxc + 1) + " columns, the line has " + std::to_string(ncols));
  }
  if (!started) fail_input(path + ": no data line (expected at least 3 numbers per line)");
  // The first point sets the offset (as CloudBuilder takes it); the parts
  // from its line on read it again with the rest (and check its values).
  {
    CloudBuilder builder(cloud, false, col.i >= 0);
    if (!builder.add(v[col.x], v[col.y], v[col.z])) fail_line(path, line_no, "coordinate is not finite");
  }
  --line_no;  // the lines before the parts
  // Parts that end after a newline.
  const size_t part_bytes = std::max<size_t>(1, parts_of.text_bytes);
  std::vector<std::string_view> texts;
  for (size_t a = first; a < all.size();) {
    size_t b = std::min(all.size(), a + part_bytes);
    if (b < all.size()) {
      const size_t nl = all.find('\n', b);
      b = nl == std::string_view::npos ? all.size() : nl + 1;
    }
    texts.push_back(all.substr(a, b - a));
    a = b;
  }
  std::vector<Part> parts(texts.size());
#pragma omp parallel for schedule(dynamic)
  for (int64_t k = 0; k < int64_t(texts.size()); ++k) {
    try {  // (no exception may leave the parallel region)
      parse_part(texts[size_t(k)], ncols, decimal_comma, col, cloud.offset, parts[size_t(k)]);
    } catch (const std::bad_alloc&) {
      parts[size_t(k)].bad = true, parts[size_t(k)].why = "out of memory";
    }
  }
  std::vector<size_t> at(parts.size() + 1, 0);  // each part's first point
  float rgb_max = 0;
  for (size_t k = 0; k < parts.size(); ++k) {
    const Part& part = parts[k];
    if (part.bad) fail_line(path, line_no + part.lines, part.why);
    line_no += part.lines;
    at[k + 1] = at[k] + part.positions.size();
    rgb_max = std::max(rgb_max, part.rgb_max);
  }
  // Joined in order; colors are 0..255, or 0..1 when no value in the file
  // exceeds 1.
  const size_t total = at.back();
  CloudBuilder(cloud, col.r >= 0, col.i >= 0).reserve(total);
  cloud.positions.resize(total);
  if (col.i >= 0) cloud.intensity.resize(total);
  if (col.r >= 0) cloud.colors.resize(total);
  const float scale = rgb_max <= 1.0f ? 255.0f : 1.0f;
#pragma omp parallel for schedule(dynamic)
  for (int64_t k = 0; k < int64_t(parts.size()); ++k) {
    const Part& part = parts[size_t(k)];
    const size_t a = at[size_t(k)];
    std::copy(part.positions.begin(), part.positions.end(), cloud.positions.begin() + int64_t(a));
    if (col.i >= 0) std::copy(part.intensity.begin(), part.intensity.end(), cloud.intensity.begin() + int64_t(a));
    if (col.r >= 0)
      for (size_t i = 0; i < part.positions.size(); ++i) {
        const float* c = &part.rgb[3 * i];
        cloud.colors[a + i] = pack_rgb(clamp8(c[0] * scale), clamp8(c[1] * scale), clamp8(c[2] * scale));
      }
  }
  return cloud;
}

}  // namespace ssvis::io
