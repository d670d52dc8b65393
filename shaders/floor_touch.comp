// Bench floor: write (F_FIRST) or read every word of a buffer once, as the
// frame buffers of one frame must be.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_COLOR) buffer Words { uint words[]; };
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };
layout(location = U_SIZE) uniform ivec2 u_size;  // words: u_size.x per row, u_size.y rows
layout(location = U_FLAGS) uniform int u_flags;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  if ((u_flags & F_FIRST) != 0)
    words[i] = i ^ 0x5bd1e995u;
  else if (words[i] == 0xdeadbeefu)
    atomicAdd(counters[0], 1u);
}
