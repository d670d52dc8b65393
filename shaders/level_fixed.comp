// Stage 3, fixed rule: the same level at every pixel with a point.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_LEVEL) writeonly buffer Level { uint level[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_LEVEL) uniform int u_level;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  level[i] = index[i] != SSVIS_NO_POINT ? uint(u_level) : 0u;
}
