// Stage 3, density rule: the 3x3 median of the cell levels over the cells
// that have one (the lower middle of an even count), or a copy (no F_MEDIAN).
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
struct Cell { float zmin; uint front_count; float sigma; int raw_level; int cell_level; };
layout(std430, binding = B_CELLS) buffer Cells { Cell cells[]; };
layout(location = U_GRID) uniform ivec2 u_grid;
layout(location = U_FLAGS) uniform int u_flags;

// The raw level of cell g, -1 when empty or outside the grid.
int level_at(ivec2 g) {
  if (g.x < 0 || g.y < 0 || g.x >= u_grid.x || g.y >= u_grid.y) return -1;
  return cells[uint(g.y) * uint(u_grid.x) + uint(g.x)].raw_level;
}

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  if (g.x >= u_grid.x || g.y >= u_grid.y) return;
  const uint c = uint(g.y) * uint(u_grid.x) + uint(g.x);
  const int own = cells[c].raw_level;
  if (own < 0 || (u_flags & F_MEDIAN) == 0) {
    cells[c].cell_level = own;
    return;
  }
  // The ((n - 1) / 2)-th smallest of the n levels around: the least m that
  // more than that many do not exceed (levels are small; no sorting).
  int n = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) n += level_at(g + ivec2(dx, dy)) >= 0 ? 1 : 0;
  const int k = (n - 1) / 2;
  int median = own;
  for (int m = 0; m < 128; ++m) {
    int count = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int l = level_at(g + ivec2(dx, dy));
        count += l >= 0 && l <= m ? 1 : 0;
      }
    if (count > k) {
      median = m;
      break;
    }
  }
  cells[c].cell_level = median;
}
