// Bench floor: read every position of a chunk once (what the projection
// must read), and with F_CARRIED each point's color or intensity word
// (B_ATTRIB), which the projection reads where the keys carry them. The sum
// is written only when it hits an impossible value, so the reads cannot be
// skipped and nothing else is written.
layout(local_size_x = SSVIS_LOCAL_1D) in;
layout(std430, binding = B_POSITIONS) readonly buffer Positions { float positions[]; };
layout(std430, binding = B_ATTRIB) readonly buffer Attrib { uint attrib[]; };
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };
layout(location = U_COUNT) uniform uint u_count;
layout(location = U_FLAGS) uniform int u_flags;

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i >= u_count) return;
  float s = positions[3u * i] + positions[3u * i + 1u] + positions[3u * i + 2u];
  if ((u_flags & F_CARRIED) != 0) s += float(attrib[i] & 1u);
  if (s == -1234.5678) atomicAdd(counters[0], 1u);
}
