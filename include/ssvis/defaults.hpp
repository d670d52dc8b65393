// The default parameters of the occlusion rules, in one place. Calibrated on
// the built-in scene with tools/calibrate.cpp; docs/calibration.md records the
// run and the reasoning.
#pragma once

namespace ssvis {

constexpr double kDefaultFixedLevel = 4;
constexpr double kDefaultDepthP = 150;      // pixels x scene units
constexpr double kDefaultDensityP = 5.0;    // p'
constexpr double kDefaultThreshold = 0.20;  // mean openness below which a point is occluded
constexpr double kDefaultFrontE = 0.04;     // scene units (the paper's e; used when e_cells = 0)
// The front threshold relative to the cell: e = 4 cell widths at the cell's
// nearest depth. Unit-free and view-independent (docs/evaluation.md).
constexpr double kDefaultFrontECells = 4.0;

}  // namespace ssvis
