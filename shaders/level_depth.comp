// Stage 3, depth rule (L = p / z): z is the nearest depth of the pixel's
// block on pyramid level U_LEVEL (3, or the top); the level is the count of
// bounds z does not exceed (depth_level_bounds: level_from_side without logs).
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_Z0) readonly buffer Z0 { float z0[]; };
layout(std430, binding = B_ZUP) readonly buffer ZUp { float zup[]; };
layout(std430, binding = B_LEVEL) writeonly buffer Level { uint level[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_LEVEL) uniform int u_k;
layout(location = U_TOP) uniform int u_levels;  // bounds used: min(max_level, 12)
layout(location = U_BOUNDS) uniform float u_bounds[12];
layout(location = U_LEVEL_SIZE) uniform ivec2 u_level_size[SSVIS_MAX_LEVELS];
layout(location = U_LEVEL_OFFSET) uniform uint u_level_offset[SSVIS_MAX_LEVELS];

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  if (index[i] == SSVIS_NO_POINT) {
    level[i] = 0u;
    return;
  }
  const ivec2 c = p >> u_k;
  const uint j = uint(c.y) * uint(u_level_size[u_k].x) + uint(c.x);
  const float z = u_k == 0 ? z0[j] : zup[u_level_offset[u_k] + j];
  uint l = 0u;
  for (int b = 0; b < u_levels; ++b) l += z <= u_bounds[b] ? 1u : 0u;
  level[i] = l;
}
