// One row of shading without eye-dome lighting (stage 6's per-row kernel),
// for shade() and for the fill that shades each row as it fills it
// (fill_and_shade): one function, so both write the same bytes.
#pragma once
#include "ssvis/stages.hpp"

namespace ssvis {

// Pixels 0 .. W - 1 of a row: background x (1 - weight) + color x weight,
// the background where the weight is not above 0.
void shade_plain_row(const float* weight, const Vec3f* color, const ShadeOptions& options, int W, Rgb8* out);

}  // namespace ssvis
