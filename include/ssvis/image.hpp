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

// Asks the kernel to back the 2 MiB pages that lie wholly within [p, p +
// bytes) with huge pages, now (Linux's MADV_COLLAPSE, 6.1 on). Advice only:
// the contents stay; false where the kernel refused (an older kernel,
// transparent huge pages off, no memory), and nothing changes then.
bool advise_huge_pages(const void* p, size_t bytes);
// Storage for images, advised to be backed by 2 MiB pages before its first
// touch (Linux): 2 MiB or more in a mapping of its own from a 2 MiB
// boundary; 256 KiB to 2 MiB in a shared 2 MiB chunk; less from operator
// new (and everything from operator new under ASan). Freed by free_big
// with the same size. Images are read and written all over every frame:
// with 4 KiB pages their accesses miss the TLB (docs/performance.md,
// eighteenth round).
void* allocate_big(size_t bytes);
void free_big(void* p, size_t bytes) noexcept;

template <class T>
struct BigAllocator {
  using value_type = T;
  BigAllocator() = default;
  template <class U>
  BigAllocator(const BigAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(allocate_big(n * sizeof(T))); }
  void deallocate(T* p, size_t n) noexcept { free_big(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const BigAllocator<U>&) const { return true; }
};

// An image's pixels.
template <class T>
using ImageData = std::vector<T, BigAllocator<T>>;

template <class T>
struct Image {
  int width = 0;
  int height = 0;
  ImageData<T> data;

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
