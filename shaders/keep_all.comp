// Method none: every projected point is kept.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_MASK) writeonly buffer Mask { uint mask[]; };
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };
layout(location = U_SIZE) uniform ivec2 u_size;

shared uint s_kept;

void main() {
  if (gl_LocalInvocationIndex == 0u) s_kept = 0u;
  barrier();
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x < u_size.x && p.y < u_size.y) {
    const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
    const bool has = index[i] != SSVIS_NO_POINT;
    mask[i] = has ? MASK_KEPT : MASK_EMPTY;
    if (has) atomicAdd(s_kept, 1u);
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u && s_kept > 0u) atomicAdd(counters[C_KEPT], s_kept);
}
