// libFuzzer target for the point cloud readers. The first byte picks the
// format; the rest is the file. Any input must give a cloud or an
// ssvis::Error(Input): never a crash, an out-of-bounds read (ASan) or
// another exception. And the readers' parts (io::Parts) shrunk to a few
// bytes or points must give the same cloud, bit for bit, or the same error:
// small inputs then cross the parts' boundaries as large files do.
//
//   cmake -S . -B build-fuzz -G Ninja -DSSVIS_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++
//   cmake --build build-fuzz --target fuzz_readers
//   mkdir -p fuzz/corpus-run && build-fuzz/fuzz_readers -max_total_time=60 fuzz/corpus-run fuzz/corpus
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "io/io_common.hpp"
#include "ssvis/error.hpp"
#include "ssvis/io.hpp"

namespace {

struct Outcome {
  bool ok = false;
  ssvis::PointCloud cloud;
  std::string error;
};

Outcome read(const char* name, const uint8_t* data, size_t size, const ssvis::io::Parts& parts) {
  Outcome o;
  try {
    o.cloud = ssvis::io::read_cloud_bytes(name, data, size, parts);
    if (o.cloud.size() == 0) std::abort();  // an empty cloud must be an error
    o.ok = true;
  } catch (const ssvis::Error& e) {
    if (e.kind() != ssvis::ErrorKind::Input) std::abort();
    o.error = e.what();
  }
  return o;
}

template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* names[] = {"f.ply", "f.pcd", "f.las", "f.xyz", "f.csv", "f.pts"};
  const char* name = names[data[0] % 6];
  const Outcome a = read(name, data + 1, size - 1, ssvis::io::Parts{});
  const ssvis::io::Parts small{1 + size % 13, 1 + size % 5};
  const Outcome b = read(name, data + 1, size - 1, small);
  if (a.ok != b.ok || a.error != b.error || a.cloud.offset != b.cloud.offset ||
      !same_bits(a.cloud.positions, b.cloud.positions) || !same_bits(a.cloud.colors, b.cloud.colors) ||
      !same_bits(a.cloud.intensity, b.cloud.intensity))
    std::abort();  // the parts changed the result
  return 0;
}
