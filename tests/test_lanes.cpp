// The one operation of the vector layer (src/cpu/lanes.hpp) that is not
// IEEE-exact: rsqrt_approx, an estimate whose bits differ between CPUs. The
// occlusion test's filter (occlusion_row.inl) relies on its stated error
// bound, kRsqrtError; this checks the bound on the CPU the tests run on, at
// each width it has.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>

#include "cpu/lanes.hpp"
#include "ssvis/stages.hpp"

#if defined(__AVX2__)
namespace {

// What rsqrt_approx gave over the sampled floats: the largest relative
// error over the normal ones, and whether each special value came out as
// stated (denormals: +inf or within the bound).
struct RsqrtCheck {
  double worst = 0;
  size_t normals = 0;
  bool specials = true;
};

// The floats sampled: every 127th bit pattern of the positive normals (all
// exponents and mantissas, 16.8 million values), every 4099th denormal, and +0, +inf.
// `approx` estimates n floats (n: the lane width) in place.
template <int n, class Approx>
RsqrtCheck check_rsqrt(Approx approx, double bound) {
  RsqrtCheck c;
  float v[n], r[n];
  auto run = [&](uint32_t first, uint32_t last, uint32_t step, bool normal) {
    for (uint64_t b = first; b <= last;) {
      int k = 0;
      for (; k < n && b <= last; ++k, b += step) {
        const uint32_t bits = uint32_t(b);
        std::memcpy(&v[k], &bits, sizeof(float));
      }
      for (int j = k; j < n; ++j) v[j] = 1.0f;
      std::memcpy(r, v, sizeof r);
      approx(r);
      for (int j = 0; j < k; ++j) {
        const double exact = 1.0 / std::sqrt(double(v[j]));
        const double err = std::fabs(double(r[j]) / exact - 1.0);
        if (normal) {
          c.worst = std::max(c.worst, err);
          ++c.normals;
        } else if (!(r[j] == INFINITY || err <= bound)) {
          c.specials = false;
        }
      }
    }
  };
  run(0x00800000u, 0x7f7fffffu, 127, true);
  run(1, 0x007fffffu, 4099, false);
  float z[n], inf[n];
  for (int j = 0; j < n; ++j) z[j] = 0.0f, inf[j] = INFINITY;
  approx(z);
  approx(inf);
  for (int j = 0; j < n; ++j) c.specials = c.specials && z[j] == INFINITY && inf[j] == 0.0f;
  return c;
}

void rsqrt8(float* p) {
  using S = ssvis::lanes::Lanes8;
  _mm256_storeu_ps(p, S::rsqrt_approx(S::load(p)));
}

#if SSVIS_WIDE
SSVIS_WIDE_BEGIN
void rsqrt16(float* p) {
  using S = ssvis::lanes::Lanes16;
  _mm512_storeu_ps(p, S::rsqrt_approx(S::load(p)));
}
SSVIS_WIDE_END
#endif

}  // namespace

TEST(Lanes, RsqrtApproxIsWithinItsStatedError) {
  const double bound8 = double(ssvis::lanes::Lanes8::kRsqrtError);
  const RsqrtCheck c8 = check_rsqrt<8>(rsqrt8, bound8);
  EXPECT_GT(c8.normals, 16000000u);
  EXPECT_LE(c8.worst, bound8);
  EXPECT_GT(c8.worst, 0.0);  // the errors were measured
  EXPECT_TRUE(c8.specials);
#if SSVIS_WIDE
  if (!ssvis::wide_simd_supported()) GTEST_SKIP() << "this CPU or build has no AVX-512 path";
  const double bound16 = double(ssvis::lanes::Lanes16::kRsqrtError);
  const RsqrtCheck c16 = check_rsqrt<16>(rsqrt16, bound16);
  EXPECT_LE(c16.worst, bound16);
  EXPECT_GT(c16.worst, 0.0);
  EXPECT_TRUE(c16.specials);
#endif
}
#endif
