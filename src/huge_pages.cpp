// Huge pages for the large buffers: the points and the frame's images are
// read and written all over every frame, and with 4 KiB pages their
// accesses miss the TLB (see docs/performance.md, eighteenth round).
#include <cstdint>
#include <cstdlib>
#include <new>

#include "ssvis/image.hpp"
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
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

// Where the sanitizer watches the heap, big images stay on it (ASan does
// not check mmap'd memory).
#if defined(__linux__) && !defined(__SANITIZE_ADDRESS__)
#define SSVIS_BIG_MMAP 1
#else
#define SSVIS_BIG_MMAP 0
#endif

#if SSVIS_BIG_MMAP
namespace {
size_t page_rounded(size_t bytes) {
  const size_t page = size_t(sysconf(_SC_PAGESIZE));
  return (bytes + page - 1) / page * page;
}
}  // namespace
#endif

// A mapping of its own, not malloc's: malloc serves large blocks from its
// heap once some have been freed (its mmap threshold rises), memory already
// touched in 4 KiB pages, which the advice no longer changes.
void* allocate_big(size_t bytes) {
  if (bytes < kHugePage) return ::operator new(bytes);
#if SSVIS_BIG_MMAP
  const size_t len = page_rounded(bytes);
  void* m = mmap(nullptr, len + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) throw std::bad_alloc();
  const uintptr_t lo = uintptr_t(m), hi = lo + len + kHugePage;
  const uintptr_t a = (lo + kHugePage - 1) & ~uintptr_t(kHugePage - 1);
  if (a > lo) munmap(m, a - lo);
  if (hi > a + len) munmap(reinterpret_cast<void*>(a + len), hi - (a + len));
  void* p = reinterpret_cast<void*>(a);
  madvise(p, len & ~(kHugePage - 1), MADV_HUGEPAGE);
  return p;
#else
  return ::operator new(bytes, std::align_val_t(kHugePage));
#endif
}

void free_big(void* p, size_t bytes) noexcept {
  if (bytes < kHugePage) {
    ::operator delete(p);
    return;
  }
#if SSVIS_BIG_MMAP
  munmap(p, page_rounded(bytes));
#else
  ::operator delete(p, std::align_val_t(kHugePage));
#endif
}

}  // namespace ssvis
