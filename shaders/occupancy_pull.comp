// Stage 5d: the occupancy pyramid for the background test: a cell is
// occupied when one of its 2x2 children is (edge cells repeat the last row
// and column).
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_OCC_IN) readonly buffer OccIn { uint c[]; };
layout(std430, binding = B_OCC_OUT) writeonly buffer OccOut { uint o[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_IN_SIZE) uniform ivec2 u_in_size;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint w = uint(u_in_size.x);
  const uint x0 = uint(2 * p.x), y0 = uint(2 * p.y);
  const uint x1 = uint(min(2 * p.x + 1, u_in_size.x - 1)), y1 = uint(min(2 * p.y + 1, u_in_size.y - 1));
  o[uint(p.y) * uint(u_size.x) + uint(p.x)] = c[y0 * w + x0] | c[y0 * w + x1] | c[y1 * w + x0] | c[y1 * w + x1];
}
