// The A/B driver's two sides (side.cpp, compiled once per library) and what
// main.cpp passes them. Plain types only: each side has its own ssvis.
#pragma once
#include <array>
#include <cstddef>
#include <string>

struct AbSetup {
  std::string input;      // a cloud file; empty: the built-in room
  size_t points = 10'000'000;  // the room's
  int frames = 60;        // views on the path
  int width = 1024, height = 1024;
  char method = 'y';      // n(one), f(ixed), d(epth), y: density
};
// Stage times of one frame, ms: project, pyramid, levels, occlusion, fill
// (and shade), total.
struct AbTimes {
  std::array<double, 6> ms;
};
AbTimes ssvis_ab_new(const AbSetup& s, int view);
AbTimes ssvis_ab_old(const AbSetup& s, int view);
