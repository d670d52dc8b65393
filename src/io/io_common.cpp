#include "io_common.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "ssvis/io.hpp"

namespace ssvis {
namespace io {

MappedFile::MappedFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) fail_input(path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    fail_input(path + ": not a regular file");
  }
  size_ = size_t(st.st_size);
  if (size_ > 0) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      ::close(fd);
      fail_input(path + ": cannot map: " + std::strerror(errno));
    }
    ::madvise(p, size_, MADV_SEQUENTIAL);
    data_ = static_cast<const uint8_t*>(p);
  }
  ::close(fd);
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(const_cast<uint8_t*>(data_), size_);
}

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

bool LineReader::next(std::string_view& line) {
  if (pos_ >= all_.size()) return false;
  size_t e = all_.find('\n', pos_);
  if (e == std::string_view::npos) e = all_.size();
  line = all_.substr(pos_, e - pos_);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  pos_ = std::min(all_.size(), e + 1);
  ++line_no_;
  return true;
}

int scalar_size(Scalar t) {
  switch (t) {
    case Scalar::I8: case Scalar::U8: return 1;
    case Scalar::I16: case Scalar::U16: return 2;
    case Scalar::I32: case Scalar::U32: case Scalar::F32: return 4;
    case Scalar::I64: case Scalar::U64: case Scalar::F64: return 8;
  }
  return 1;
}

bool lzf_decompress(const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size) {
  size_t ip = 0, op = 0;
  while (ip < in_size) {
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {  // literal run of ctrl + 1 bytes
      const size_t len = ctrl + 1;
      if (ip + len > in_size || op + len > out_size) return false;
      std::memcpy(out + op, in + ip, len);
      ip += len, op += len;
    } else {  // back reference
      size_t len = ctrl >> 5;
      if (len == 7) {
        if (ip >= in_size) return false;
        len += in[ip++];
      }
      len += 2;
      if (ip >= in_size) return false;
      const size_t back = ((ctrl & 0x1f) << 8) + in[ip++] + 1;
      if (back > op || op + len > out_size) return false;
      for (size_t k = 0; k < len; ++k, ++op) out[op] = out[op - back];  // may overlap
    }
  }
  return op == out_size;
}

}  // namespace io

namespace {

std::string lower_extension(const std::string& path) {
  std::string ext;
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of('/');
  if (dot != std::string::npos && (slash == std::string::npos || dot > slash))
    ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

}  // namespace

PointCloud io::read_cloud_bytes(const std::string& name, const uint8_t* data, size_t size, const Parts& parts) {
  const std::string ext = lower_extension(name);
  const io::Bytes b{data, size};
  PointCloud c;
  if (ext == "ply") c = io::read_ply(name, b);
  else if (ext == "pcd") c = io::read_pcd(name, b, parts);
  else if (ext == "las") c = io::read_las(name, b, parts);
  else if (ext == "laz") fail_input(name + ": LAZ (compressed LAS) is not supported; decompress it to .las first");
  else if (ext == "xyz" || ext == "txt" || ext == "pts" || ext == "csv") c = io::read_text(name, b, parts);
  else fail_input(name + ": unknown extension '." + ext + "' (expected .ply .pcd .las .xyz .txt .pts .csv)");
  if (c.size() == 0) fail_input(name + ": the cloud has no points");
  return c;
}

PointCloud read_cloud_bytes(const std::string& name, const uint8_t* data, size_t size) {
  return io::read_cloud_bytes(name, data, size, io::Parts{});
}

PointCloud read_cloud(const std::string& path) {
  io::MappedFile f(path);
  return read_cloud_bytes(path, f.data(), f.size());
}

PointCloud read_clouds(const std::vector<std::string>& paths) {
  if (paths.empty()) fail_usage("no input file");
  PointCloud out = read_cloud(paths[0]);
  for (size_t f = 1; f < paths.size(); ++f) {
    PointCloud c = read_cloud(paths[f]);
    const size_t n0 = out.size();
    const double d[3] = {c.offset[0] - out.offset[0], c.offset[1] - out.offset[1], c.offset[2] - out.offset[2]};
    out.positions.reserve(n0 + c.size());
    for (const Vec3f& p : c.positions)
      out.positions.push_back(Vec3f{float(p.x + d[0]), float(p.y + d[1]), float(p.z + d[2])});
    if (out.has_color() && c.has_color())
      out.colors.insert(out.colors.end(), c.colors.begin(), c.colors.end());
    else
      out.colors.clear();
    if (out.has_intensity() && c.has_intensity())
      out.intensity.insert(out.intensity.end(), c.intensity.begin(), c.intensity.end());
    else
      out.intensity.clear();
  }
  return out;
}

}  // namespace ssvis
