// libFuzzer target for the point cloud readers. The first byte picks the
// format; the rest is the file. Any input must give a cloud or an
// ssvis::Error(Input): never a crash, an out-of-bounds read (ASan) or
// another exception.
//
//   cmake -S . -B build-fuzz -G Ninja -DSSVIS_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++
//   cmake --build build-fuzz --target fuzz_readers
//   mkdir -p fuzz/corpus-run && build-fuzz/fuzz_readers -max_total_time=60 fuzz/corpus-run fuzz/corpus
#include <cstdint>
#include <cstdlib>

#include "ssvis/error.hpp"
#include "ssvis/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* names[] = {"f.ply", "f.pcd", "f.las", "f.xyz", "f.csv", "f.pts"};
  const char* name = names[data[0] % 6];
  try {
    ssvis::PointCloud c = ssvis::read_cloud_bytes(name, data + 1, size - 1);
    if (c.size() == 0) std::abort();  // an empty cloud must be an error
  } catch (const ssvis::Error& e) {
    if (e.kind() != ssvis::ErrorKind::Input) std::abort();
  }
  return 0;
}
