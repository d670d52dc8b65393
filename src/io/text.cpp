// Text point clouds (.xyz .txt .pts .csv): one point a line.
//
// Columns without a header: 3 = x y z; 4 = x y z intensity; 6 = x y z r g b;
// 7 = x y z intensity r g b (Leica PTS); any other count >= 3 = x y z and the
// rest ignored. A header line naming the columns (x, y, z, r/red, g/green,
// b/blue, i/intensity, any case) chooses them instead. Lines before the first
// data line that are not data (headers, the PTS count) are skipped; blank and
// '#' or '//' lines are skipped anywhere. Colors are 0..255, or 0..1 when no
// color value in the file exceeds 1.
#include <algorithm>
#include <memory>
#include <vector>

#include "io_common.hpp"
#include "ssvis/io.hpp"

namespace ssvis::io {
namespace {

bool is_sep(char c) { return c == ' ' || c == '\t' || c == ',' || c == ';' || c == '\r'; }

void split(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_sep(line[i])) ++i;
    size_t j = i;
    while (j < line.size() && !is_sep(line[j])) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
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

bool columns_from_header(const std::vector<std::string_view>& tok, Columns& c) {
  Columns h{-1, -1, -1, -1, -1, -1, -1};
  for (int k = 0; k < int(tok.size()); ++k) {
    const std::string n = lower(tok[size_t(k)]);
    if (n == "x" || n == "//x") h.x = k;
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

PointCloud read_text(const std::string& path, const Bytes& f) {
  const std::string_view all = f.view();
  std::vector<std::string_view> tok, header;
  Columns col;
  bool have_header = false, started = false;
  size_t ncols = 0;
  PointCloud cloud;
  std::vector<float> rgb;  // raw color values, scaled once the range is known
  float rgb_max = 0;
  size_t pos = 0, line_no = 0;
  std::unique_ptr<CloudBuilder> out;
  while (pos < all.size()) {
    size_t e = all.find('\n', pos);
    if (e == std::string_view::npos) e = all.size();
    std::string_view line = all.substr(pos, e - pos);
    pos = e + 1;
    ++line_no;
    split(line, tok);
    if (tok.empty() || tok[0].substr(0, 1) == "#" || (tok[0].substr(0, 2) == "//" && !started && !columns_from_header(tok, col)))
      continue;
    double v[64];
    const size_t n = std::min<size_t>(tok.size(), 64);
    bool numeric = tok.size() >= 3 && tok.size() <= 64;
    for (size_t k = 0; k < n && numeric; ++k) numeric = parse_double(tok[k], v[k]);
    if (!started) {
      if (!numeric) {
        header = tok;
        have_header = columns_from_header(tok, col);
        if (!have_header) col = Columns{};
        continue;
      }
      started = true;
      ncols = tok.size();
      if (!have_header) {
        if (ncols == 4 || ncols == 7) col.i = 3;
        if (ncols == 6) col.r = 3, col.g = 4, col.b = 5;
        if (ncols == 7) col.r = 4, col.g = 5, col.b = 6;
      }
      const int maxc = std::max({col.x, col.y, col.z, col.r, col.g, col.b, col.i});
      if (maxc >= int(ncols))
        fail_line(path, line_no, std::string("the header names ") + std::to_string(maxc + 1) + " columns, the line has " + std::to_string(ncols));
      out = std::make_unique<CloudBuilder>(cloud, false, col.i >= 0);
      // A rough count from the line length, to reserve once.
      const size_t guess = all.size() / std::max<size_t>(8, line.size() + 1) + 1;
      cloud.positions.reserve(guess);
      if (col.i >= 0) cloud.intensity.reserve(guess);
      if (col.r >= 0) rgb.reserve(3 * guess);
    } else if (tok.size() != ncols || !numeric) {
      if (tok.size() != ncols)
        fail_line(path, line_no, std::string("expected ") + std::to_string(ncols) + " values, found " + std::to_string(tok.size()));
      for (size_t k = 0; k < tok.size(); ++k)
        if (!parse_double(tok[k], v[k])) fail_line(path, line_no, std::string("'").append(tok[k]) + "' is not a number");
    }
    if (!out->add(v[col.x], v[col.y], v[col.z])) fail_line(path, line_no, "coordinate is not finite");
    if (col.i >= 0) out->intensity(float(v[col.i]));
    if (col.r >= 0) {
      for (int c : {col.r, col.g, col.b}) {
        if (!std::isfinite(v[c]) || v[c] < 0) fail_line(path, line_no, "color value is negative or not finite");
        rgb.push_back(float(v[c]));
        rgb_max = std::max(rgb_max, float(v[c]));
      }
    }
  }
  if (!started) fail_input(path + ": no data line (expected at least 3 numbers per line)");
  if (!rgb.empty()) {
    const float s = rgb_max <= 1.0f ? 255.0f : 1.0f;
    cloud.colors.resize(cloud.size());
    for (size_t k = 0; k < cloud.size(); ++k)
      cloud.colors[k] = pack_rgb(clamp8(rgb[3 * k] * s), clamp8(rgb[3 * k + 1] * s), clamp8(rgb[3 * k + 2] * s));
  }
  return cloud;
}

}  // namespace ssvis::io
