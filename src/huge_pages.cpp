// Huge pages for the large buffers: the points and the frame's images are
// read and written all over every frame, and with 4 KiB pages their
// accesses miss the TLB (see docs/performance.md, eighteenth round).
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <new>
#include <unordered_map>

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

// len bytes (whole pages) from a 2 MiB boundary, in a mapping of their own,
// madvised before their first touch.
void* map_huge(size_t len) {
  void* m = mmap(nullptr, len + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) throw std::bad_alloc();
  const uintptr_t lo = uintptr_t(m), hi = lo + len + kHugePage;
  const uintptr_t a = (lo + kHugePage - 1) & ~uintptr_t(kHugePage - 1);
  if (a > lo) munmap(m, a - lo);
  if (hi > a + len) munmap(reinterpret_cast<void*>(a + len), hi - (a + len));
  void* p = reinterpret_cast<void*>(a);
  madvise(p, len & ~(kHugePage - 1), MADV_HUGEPAGE);
  return p;
}

// Blocks of kMedium .. 2 MiB share 2 MiB pages: each chunk hands out
// blocks from its start, and is unmapped when its last block is freed
// (the chunk being filled is kept, and refilled from its start when its
// blocks are all freed). A block's space is not reused while its chunk
// holds others: images are allocated once per size.
constexpr size_t kMedium = size_t(256) << 10;
struct Pool {
  std::mutex m;
  uintptr_t current = 0;  // the chunk being filled, and the bytes it has handed out
  size_t used = 0;
  std::unordered_map<uintptr_t, int> live;  // blocks not yet freed, per chunk
};
Pool& pool() {
  static Pool* p = new Pool;  // never destroyed: images may outlive static destructors
  return *p;
}

void* allocate_medium(size_t bytes) {
  const size_t len = page_rounded(bytes);
  Pool& p = pool();
  const std::lock_guard<std::mutex> lock(p.m);
  if (!p.current || p.used + len > kHugePage) {
    p.current = uintptr_t(map_huge(kHugePage));
    p.used = 0;
    p.live[p.current] = 0;
  }
  void* block = reinterpret_cast<void*>(p.current + p.used);
  p.used += len;
  ++p.live[p.current];
  return block;
}

void free_medium(void* block) noexcept {
  const uintptr_t chunk = uintptr_t(block) & ~uintptr_t(kHugePage - 1);
  Pool& p = pool();
  const std::lock_guard<std::mutex> lock(p.m);
  auto it = p.live.find(chunk);
  if (it == p.live.end() || --it->second > 0) return;
  if (chunk == p.current) {
    p.used = 0;
  } else {
    munmap(reinterpret_cast<void*>(chunk), kHugePage);
    p.live.erase(it);
  }
}

}  // namespace
#endif

// A mapping of its own, not malloc's: malloc serves large blocks from its
// heap once some have been freed (its mmap threshold rises), memory already
// touched in 4 KiB pages, which the advice no longer changes.
void* allocate_big(size_t bytes) {
#if SSVIS_BIG_MMAP
  if (bytes < kMedium) return ::operator new(bytes);
  if (bytes < kHugePage) return allocate_medium(bytes);
  return map_huge(page_rounded(bytes));
#else
  if (bytes < kHugePage) return ::operator new(bytes);
  return ::operator new(bytes, std::align_val_t(kHugePage));
#endif
}

void free_big(void* p, size_t bytes) noexcept {
#if SSVIS_BIG_MMAP
  if (bytes < kMedium)
    ::operator delete(p);
  else if (bytes < kHugePage)
    free_medium(p);
  else
    munmap(p, page_rounded(bytes));
#else
  if (bytes < kHugePage)
    ::operator delete(p);
  else
    ::operator delete(p, std::align_val_t(kHugePage));
#endif
}

}  // namespace ssvis
