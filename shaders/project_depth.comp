// Stage 1a: the nearest depth per pixel, as 32-bit atomicMin on the float's
// bits (positive floats order like their bits; no 64-bit atomics needed).
layout(local_size_x = SSVIS_LOCAL_1D) in;
#include "project.glsl"
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };

shared uint s_culled;

void main() {
  if (gl_LocalInvocationIndex == 0u) s_culled = 0u;
  barrier();
  const uint i = gl_GlobalInvocationID.x;
  if (i < u_count) {
    float z;
    const uint pix = project_point(i, z);
    if (pix == SSVIS_NO_POINT)
      atomicAdd(s_culled, 1u);
    else
      atomicMin(depth_bits[pix], floatBitsToUint(z));
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u && s_culled > 0u) atomicAdd(counters[C_CULLED], s_culled);
}
