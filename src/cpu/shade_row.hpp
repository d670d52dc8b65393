// One row of shading without eye-dome lighting (stage 6's per-row kernel),
// for shade() and for the fill that shades each row as it fills it
// (fill_and_shade): one function, so both write the same bytes.
#pragma once
#include "ssvis/stages.hpp"

namespace ssvis {

static_assert(sizeof(Rgb8) == 3, "rows of Rgb8 are written as bytes, 3 a pixel");

// The background as the shading mixes it: its channels as 0..1, and its
// bytes (what a pixel of weight 0 gets, in the vector kernels).
struct Background {
  float c[3];
  int32_t bytes[3];
  // kRun pixels of the background, r g b each (the fill's runs of
  // background pixels are written from it).
  static constexpr int kRun = 64;
  uint8_t run[kRun * 3];
  explicit Background(Rgb8 b) : c{b.r / 255.0f, b.g / 255.0f, b.b / 255.0f}, bytes{b.r, b.g, b.b} {
    for (int i = 0; i < kRun; ++i) run[3 * i] = b.r, run[3 * i + 1] = b.g, run[3 * i + 2] = b.b;
  }
};

// Pixels 0 .. W - 1 of a row: background x (1 - weight) + color x weight,
// the background where the weight is not above 0.
void shade_plain_row(const float* weight, const Vec3f* color, const ShadeOptions& options, int W, Rgb8* out);

}  // namespace ssvis
