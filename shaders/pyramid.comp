// Stage 2: one level of the min-depth pyramid: each texel keeps the nearest
// child of its 2x2 block (ties keep the first in x, then y order) and the
// level-0 pixel that point came from.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_Z0) readonly buffer Z0 { float z0[]; };
layout(std430, binding = B_ZUP) buffer ZUp { float zup[]; };
layout(std430, binding = B_SRCUP) buffer SrcUp { uint srcup[]; };
layout(location = U_SIZE) uniform ivec2 u_size;        // level written
layout(location = U_IN_SIZE) uniform ivec2 u_in_size;  // level read
layout(location = U_IN_OFFSET) uniform uint u_in_offset;
layout(location = U_OUT_OFFSET) uniform uint u_out_offset;
layout(location = U_LEVEL) uniform int u_level;        // level written, >= 1

float child_z(ivec2 c) {
  const uint j = uint(c.y) * uint(u_in_size.x) + uint(c.x);
  return u_level == 1 ? z0[j] : zup[u_in_offset + j];
}
uint child_src(ivec2 c) {
  return u_level == 1 ? (uint(c.y) << 16 | uint(c.x))
                      : srcup[u_in_offset + uint(c.y) * uint(u_in_size.x) + uint(c.x)];
}

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  float best = SSVIS_INF;
  uint from = child_src(2 * p);
  for (int dy = 0; dy < 2; ++dy) {
    const int yy = 2 * p.y + dy;
    if (yy >= u_in_size.y) break;
    for (int dx = 0; dx < 2; ++dx) {
      const int xx = 2 * p.x + dx;
      if (xx >= u_in_size.x) break;
      const float v = child_z(ivec2(xx, yy));
      if (v < best) {
        best = v;
        from = child_src(ivec2(xx, yy));
      }
    }
  }
  const uint o = u_out_offset + uint(p.y) * uint(u_size.x) + uint(p.x);
  zup[o] = best;
  srcup[o] = from;
}
