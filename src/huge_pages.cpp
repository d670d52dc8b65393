// Huge pages for the large buffers: the points and the frame's images are
// read and written all over every frame, and with 4 KiB pages their
// accesses miss the TLB (see docs/performance.md, eighteenth round).
#include <cstdint>
#include <cstdlib>
#include <new>

#include "ssvis/image.hpp"
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace ssvis {
namespace {
constexpr size_t kHugePage = size_t(1) << 21;
}

bool advise_huge_pages(const void* p, size_t bytes) {
#if defined(__linux__)
  const uintptr_t a = (uintptr_t(p) + kHugePage - 1) & ~uintptr_t(kHugePage - 1);
  const uintptr_t e = (uintptr_t(p) + bytes) & ~uintptr_t(kHugePage - 1);
  if (e <= a) return true;  // no whole 2 MiB page in it
#ifndef MADV_COLLAPSE
#define MADV_COLLAPSE 25  // Linux 6.1; older kernels refuse it (EINVAL)
#endif
  void* start = reinterpret_cast<void*>(a);
  // MADV_HUGEPAGE too, so that khugepaged may still collapse what the call
  // could not, where THP is enabled for madvised regions only.
  madvise(start, e - a, MADV_HUGEPAGE);
  return madvise(start, e - a, MADV_COLLAPSE) == 0;
#else
  (void)p, (void)bytes;
  return false;
#endif
}

void* allocate_big(size_t bytes) {
  if (bytes < kHugePage) return ::operator new(bytes);
  // (Not rounded up: the pages past the last whole 2 MiB stay small.)
  void* p = nullptr;
  if (posix_memalign(&p, kHugePage, bytes) != 0) throw std::bad_alloc();
#if defined(__linux__)
  madvise(p, bytes & ~(kHugePage - 1), MADV_HUGEPAGE);
#endif
  return p;
}

void free_big(void* p, size_t bytes) noexcept {
  if (bytes < kHugePage)
    ::operator delete(p);
  else
    std::free(p);
}

}  // namespace ssvis
