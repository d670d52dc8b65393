// Includes the kernel file named by SSVIS_KERNELS (a string literal, defined
// just before) once per width: as namespace at8 with S = lanes::Lanes8 (AVX2,
// the build's own target), and as namespace at16 with S = lanes::Lanes16,
// compiled for AVX-512 (SSVIS_WIDE_BEGIN .. END) and to be called only
// where wide_simd() says so. Each copy is compiled for its own target. Used
// inside the including file's anonymous namespace, after lanes.hpp; a
// portable build (no AVX2) defines neither. No include guard: included once
// per kernel file.
#ifndef SSVIS_KERNELS
#error "define SSVIS_KERNELS before including at_each_width.inl"
#endif
#if defined(__AVX2__)
namespace at8 {
using S = lanes::Lanes8;
#include SSVIS_KERNELS
}  // namespace at8
#endif
#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
namespace at16 {
using S = lanes::Lanes16;
#include SSVIS_KERNELS
}  // namespace at16
SSVIS_WIDE_END
#endif
#undef SSVIS_KERNELS
