// Which SIMD width the image stages use (see stages.hpp).
#include <atomic>
#include <cstdlib>
#include <cstring>

#include "ssvis/stages.hpp"
#include "wide.hpp"

namespace ssvis {
namespace {
std::atomic<bool> g_wide_allowed{true};
}  // namespace

bool wide_simd_supported() {
#if SSVIS_WIDE
  // SSVIS_SIMD=avx2 in the environment rules the wide paths out for the
  // whole run (to compare, or to rule them out).
  static const bool has = [] {
    const char* e = std::getenv("SSVIS_SIMD");
    if (e && std::strcmp(e, "avx2") == 0) return false;
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq");
  }();
  return has;
#else
  return false;
#endif
}
void allow_wide_simd(bool allowed) { g_wide_allowed = allowed; }
bool wide_simd() { return g_wide_allowed && wide_simd_supported(); }

const char* simd_name() {
  if (wide_simd()) return "AVX-512";
#if defined(__AVX2__)
  return "AVX2";
#else
  return "baseline";
#endif
}

}  // namespace ssvis
