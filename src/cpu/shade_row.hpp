// One row of shading without eye-dome lighting (stage 6's per-row kernel),
// for shade() and for the fill that shades each row as it fills it
// (fill_and_shade): one function, so both write the same bytes.
#pragma once
#include "ssvis/stages.hpp"

namespace ssvis {

// The background as the shading mixes it: its channels as 0..1, and its
// bytes (what a pixel of weight 0 gets, in the vector kernels).
struct Background {
  float c[3];
  int32_t bytes[3];
  explicit Background(Rgb8 b) : c{b.r / 255.0f, b.g / 255.0f, b.b / 255.0f}, bytes{b.r, b.g, b.b} {}
};

// Pixels 0 .. W - 1 of a row: background x (1 - weight) + color x weight,
// the background where the weight is not above 0.
void shade_plain_row(const float* weight, const Vec3f* color, const ShadeOptions& options, int W, Rgb8* out);

}  // namespace ssvis
