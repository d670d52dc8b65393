// Internal to src/cpu: whether this build has the 16-lane AVX-512 paths
// (see wide_simd() in stages.hpp). They are compiled with GCC's target
// pragma, next to the AVX2 code, so a portable build (-DSSVIS_AVX2=OFF)
// keeps the generic code alone.
#pragma once

#if defined(__AVX2__) && defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define SSVIS_WIDE 1
#else
#define SSVIS_WIDE 0
#endif
