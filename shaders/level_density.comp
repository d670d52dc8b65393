// Stage 3, density rule: each pixel with a point takes its cell's level.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
struct Cell { float zmin; uint front_count; float sigma; int raw_level; int cell_level; };
layout(std430, binding = B_CELLS) readonly buffer Cells { Cell cells[]; };
layout(std430, binding = B_LEVEL) writeonly buffer Level { uint level[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_CELL) uniform int u_cell;
layout(location = U_GRID) uniform ivec2 u_grid;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const ivec2 g = p / u_cell;
  level[i] = index[i] != SSVIS_NO_POINT
                 ? uint(max(0, cells[uint(g.y) * uint(u_grid.x) + uint(g.x)].cell_level))
                 : 0u;
}
