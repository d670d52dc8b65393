// Stage 5e, one occupancy level k: an empty pixel ORs into its closed
// sectors (bit d = sector d) the occupied cells among the 8 around its cell
// on level k. F_FIRST: the first level, which also clears.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_MASK) readonly buffer Mask { uint mask[]; };
layout(std430, binding = B_OCC_IN) readonly buffer Occ { uint occ[]; };
layout(std430, binding = B_CLOSED) buffer Closed { uint closed[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_IN_SIZE) uniform ivec2 u_in_size;  // occupancy level k
layout(location = U_LEVEL) uniform int u_k;
layout(location = U_FLAGS) uniform int u_flags;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  uint bits = 0u;
  if (mask[i] == MASK_EMPTY) {
    const ivec2 c = p >> u_k;
    for (int d = 0; d < 8; ++d) {
      const int nx = c.x + kDx[d], ny = c.y + kDy[d];
      if (nx >= 0 && ny >= 0 && nx < u_in_size.x && ny < u_in_size.y &&
          occ[uint(ny) * uint(u_in_size.x) + uint(nx)] != 0u)
        bits |= 1u << uint(d);
    }
  }
  closed[i] = (u_flags & F_FIRST) != 0 ? bits : closed[i] | bits;
}
