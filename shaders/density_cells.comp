// Stage 3, density rule, per cell: zmin, the front points (z - zmin < e),
// sigma = front points / cell area and the raw level (the count of
// density_level_bounds that sigma does not exceed); -1 for an empty cell.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_POINT_DEPTH) readonly buffer PointDepth { float point_depth[]; };
struct Cell { float zmin; uint front_count; float sigma; int raw_level; int cell_level; };
layout(std430, binding = B_CELLS) buffer Cells { Cell cells[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_CELL) uniform int u_cell;
layout(location = U_GRID) uniform ivec2 u_grid;
layout(location = U_FLAGS) uniform int u_flags;
layout(location = U_PARAM) uniform float u_e;          // fixed e
layout(location = U_THRESHOLD) uniform float u_e_scale; // e = u_e_scale x zmin (F_RELATIVE_E)
layout(location = U_TOP) uniform int u_levels;
layout(location = U_BOUNDS) uniform float u_bounds[12];

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  if (g.x >= u_grid.x || g.y >= u_grid.y) return;
  const int x0 = g.x * u_cell, x1 = min(u_size.x, x0 + u_cell);
  const int y0 = g.y * u_cell, y1 = min(u_size.y, y0 + u_cell);
  float zmin = SSVIS_INF;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const uint i = uint(y) * uint(u_size.x) + uint(x);
      if (index[i] != SSVIS_NO_POINT) zmin = min(zmin, point_depth[i]);
    }
  const uint c = uint(g.y) * uint(u_grid.x) + uint(g.x);
  if (zmin == SSVIS_INF) {
    cells[c] = Cell(SSVIS_INF, 0u, 0.0, -1, -1);
    return;
  }
  precise float e = (u_flags & F_RELATIVE_E) != 0 ? u_e_scale * zmin : u_e;
  uint count = 0u;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const uint i = uint(y) * uint(u_size.x) + uint(x);
      precise float d = point_depth[i] - zmin;
      if (index[i] != SSVIS_NO_POINT && d < e) ++count;
    }
  precise float sigma = float(count) / float((x1 - x0) * (y1 - y0));
  int l = 0;
  for (int b = 0; b < u_levels; ++b) l += sigma <= u_bounds[b] ? 1 : 0;
  cells[c] = Cell(zmin, count, sigma, l, -1);
}
