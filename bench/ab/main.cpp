// The A/B driver (bench/ab/run): this tree's CPU renderer against another
// revision's in one process, the two taking turns view by view (which goes
// first alternating), so that the VM's drift falls on both alike; prints
// each stage's median per side and the change. Which side is set up first
// (loads its cloud and allocates its buffers) moves the figures by a few
// percent (--new-first: the new one; bench/ab/run runs both orders).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "ab.hpp"

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}
int usage() {
  std::fprintf(stderr,
               "usage: ssvis_ab [CLOUD] [--points N] [--frames N] [--reps N] [--size WxH] "
               "[--method none|fixed|depth|density] [--new-first]\n"
               "  CLOUD: a point cloud file (default: the built-in room, --points of it, 10000000)\n"
               "  --frames: views on the bench's path (60); --reps: passes over them (3)\n"
               "  --new-first: set up the new side before the old one\n");
  return 2;
}
}  // namespace

int main(int argc, char** argv) {
  AbSetup s;
  int reps = 3;
  bool new_first = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool more = i + 1 < argc;
    if (a == "--points" && more) s.points = size_t(std::strtoull(argv[++i], nullptr, 10));
    else if (a == "--frames" && more) s.frames = std::atoi(argv[++i]);
    else if (a == "--reps" && more) reps = std::atoi(argv[++i]);
    else if (a == "--new-first") new_first = true;
    else if (a == "--size" && more) {
      if (std::sscanf(argv[++i], "%dx%d", &s.width, &s.height) != 2) return usage();
    } else if (a == "--method" && more) {
      const std::string m = argv[++i];
      if (m != "none" && m != "fixed" && m != "depth" && m != "density") return usage();
      s.method = m == "density" ? 'y' : m[0];
    } else if (!a.empty() && a[0] != '-' && s.input.empty()) s.input = a;
    else return usage();
  }
  if (s.frames < 1 || reps < 1 || s.points < 1 || s.width < 1 || s.height < 1) return usage();
  std::fprintf(stderr, "loading %s on both sides...\n", s.input.empty() ? "the built-in room" : s.input.c_str());
  // First frames: set-up, not counted.
  if (new_first) {
    ssvis_ab_new(s, 0);
    ssvis_ab_old(s, 0);
  } else {
    ssvis_ab_old(s, 0);
    ssvis_ab_new(s, 0);
  }
  std::vector<double> t[2][6];
  for (int r = 0; r < reps; ++r)
    for (int v = 0; v < s.frames; ++v)
      for (int k = 0; k < 2; ++k) {
        const int which = (v + r) % 2 ? k : 1 - k;  // 0: old, 1: new
        const AbTimes a = which == 0 ? ssvis_ab_old(s, v) : ssvis_ab_new(s, v);
        for (int j = 0; j < 6; ++j) t[which][j].push_back(a.ms[size_t(j)]);
      }
  const char* names[6] = {"project", "pyramid", "levels", "occlusion", "fill", "frame"};
  std::printf("%d views x %d, %s side set up first, medians (ms)\n%-10s %8s %8s %8s\n", s.frames, reps,
              new_first ? "new" : "old", "stage", "old", "new", "change");
  for (int j = 0; j < 6; ++j) {
    const double a = median(t[0][j]), b = median(t[1][j]);
    std::printf("%-10s %8.3f %8.3f %+7.1f%%\n", names[j], a, b, a > 0 ? 100 * (b / a - 1) : 0.0);
  }
}
