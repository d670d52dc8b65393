// Stage 1b: among the points at a pixel's nearest depth, the lowest index
// wins (as on the CPU, where the 64-bit key orders depth, then index); with
// F_CARRIED the lowest color word (F_COLOR) or intensity's bits (B_ATTRIB:
// this chunk's packed colors or intensities), which the buffer then holds
// (the CPU's Payload::Color and Payload::Intensity; a NaN as 0x7fc00000).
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
  if (pix == SSVIS_NO_POINT || floatBitsToUint(z) != depth_bits[pix]) return;
  uint word = u_first + i;
  if ((u_flags & F_CARRIED) != 0) {
    const uint a = attrib[i];
    word = (u_flags & F_COLOR) != 0 ? (a & 0xffffffu) : ((a & 0x7fffffffu) > 0x7f800000u ? 0x7fc00000u : a);
  }
  atomicMin(index[pix], word);
}
