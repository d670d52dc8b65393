// Stage 3, density rule, one work group per cell: zmin, the front points
// (z - zmin < e), sigma = front points / cell area and the raw level (the
// count of density_level_bounds that sigma does not exceed); -1 for an
// empty cell. The group's 16 x 16 threads sweep the cell in 16 x 16 tiles
// (any cell size) and reduce in shared memory: depths are positive, so the
// minimum of their bits is the bits of their minimum.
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

shared uint s_zmin_bits, s_count;

void main() {
  const ivec2 g = ivec2(gl_WorkGroupID.xy);  // one group per cell; the grid fits the dispatch
  const int x0 = g.x * u_cell, x1 = min(u_size.x, x0 + u_cell);
  const int y0 = g.y * u_cell, y1 = min(u_size.y, y0 + u_cell);
  const ivec2 t = ivec2(gl_LocalInvocationID.xy);
  if (gl_LocalInvocationIndex == 0u) {
    s_zmin_bits = 0x7f800000u;  // +inf
    s_count = 0u;
  }
  barrier();
  uint zbits = 0x7f800000u;
  for (int y = y0 + t.y; y < y1; y += SSVIS_LOCAL_2D)
    for (int x = x0 + t.x; x < x1; x += SSVIS_LOCAL_2D) {
      const uint i = uint(y) * uint(u_size.x) + uint(x);
      if (index[i] != SSVIS_NO_POINT) zbits = min(zbits, floatBitsToUint(point_depth[i]));
    }
  atomicMin(s_zmin_bits, zbits);
  barrier();
  const float zmin = uintBitsToFloat(s_zmin_bits);
  const uint c = uint(g.y) * uint(u_grid.x) + uint(g.x);
  if (zmin == SSVIS_INF) {
    if (gl_LocalInvocationIndex == 0u) cells[c] = Cell(SSVIS_INF, 0u, 0.0, -1, -1);
    return;  // the whole group leaves: no barrier follows
  }
  precise float e = (u_flags & F_RELATIVE_E) != 0 ? u_e_scale * zmin : u_e;
  uint count = 0u;
  for (int y = y0 + t.y; y < y1; y += SSVIS_LOCAL_2D)
    for (int x = x0 + t.x; x < x1; x += SSVIS_LOCAL_2D) {
      const uint i = uint(y) * uint(u_size.x) + uint(x);
      precise float d = point_depth[i] - zmin;
      if (index[i] != SSVIS_NO_POINT && d < e) ++count;
    }
  atomicAdd(s_count, count);
  barrier();
  if (gl_LocalInvocationIndex != 0u) return;
  precise float sigma = float(s_count) / float((x1 - x0) * (y1 - y0));
  int l = 0;
  for (int b = 0; b < u_levels; ++b) l += sigma <= u_bounds[b] ? 1 : 0;
  cells[c] = Cell(zmin, s_count, sigma, l, -1);
}
