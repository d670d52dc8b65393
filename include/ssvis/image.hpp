// A plain 2D image: row-major, row 0 at the top, pixel (x, y) covers
// [x, x+1) x [y, y+1) in image coordinates, so its centre is (x+0.5, y+0.5).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace ssvis {

struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb8&) const = default;
};

template <class T>
struct Image {
  int width = 0;
  int height = 0;
  std::vector<T> data;

  Image() = default;
  Image(int w, int h, T value = T()) { resize(w, h, value); }

  // Resizes and sets every pixel to `value`; reuses the storage when the
  // capacity suffices, so per-frame calls do not allocate.
  void resize(int w, int h, T value = T()) {
    width = w;
    height = h;
    data.assign(size_t(w) * size_t(h), value);
  }
  // Resizes without setting the pixels (their values are unspecified when
  // the size changes): for stages that write every pixel anyway.
  void reshape(int w, int h) {
    width = w;
    height = h;
    data.resize(size_t(w) * size_t(h));
  }
  size_t size() const { return data.size(); }
  T& at(int x, int y) { return data[size_t(y) * size_t(width) + size_t(x)]; }
  const T& at(int x, int y) const { return data[size_t(y) * size_t(width) + size_t(x)]; }
};

}  // namespace ssvis
