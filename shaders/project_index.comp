// Stage 1b: among the points at a pixel's nearest depth, the lowest index
// wins (as on the CPU, where the 64-bit key orders depth, then index); with
// F_CARRIED the lowest color word (B_ATTRIB: this chunk's packed colors),
// which the buffer then holds (the CPU's Payload::Color).
layout(local_size_x = SSVIS_LOCAL_1D) in;
#include "project.glsl"
layout(std430, binding = B_INDEX) buffer Index { uint index[]; };
layout(std430, binding = B_ATTRIB) readonly buffer Attrib { uint attrib[]; };
layout(location = U_FLAGS) uniform int u_flags;

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i >= u_count) return;
  float z;
  const uint pix = project_point(i, z);
  if (pix != SSVIS_NO_POINT && floatBitsToUint(z) == depth_bits[pix])
    atomicMin(index[pix], (u_flags & F_CARRIED) != 0 ? (attrib[i] & 0xffffffu) : u_first + i);
}
