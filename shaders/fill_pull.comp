// Stage 5c, pull: each texel of the coarser level is the weighted mean of
// its 2x2 children, with weight min(1, sum of weights).
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_FILL_W_IN) readonly buffer WIn { float cw[]; };
layout(std430, binding = B_FILL_V_IN) readonly buffer VIn { vec4 cv[]; };
layout(std430, binding = B_FILL_W_OUT) writeonly buffer WOut { float pw[]; };
layout(std430, binding = B_FILL_V_OUT) writeonly buffer VOut { vec4 pv[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_IN_SIZE) uniform ivec2 u_in_size;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  precise float sw = 0.0;
  precise vec4 acc = vec4(0.0);
  for (int dy = 0; dy < 2; ++dy) {
    const int yy = 2 * p.y + dy;
    if (yy >= u_in_size.y) break;
    for (int dx = 0; dx < 2; ++dx) {
      const int xx = 2 * p.x + dx;
      if (xx >= u_in_size.x) break;
      const uint j = uint(yy) * uint(u_in_size.x) + uint(xx);
      const float wc = cw[j];
      if (wc <= 0.0) continue;
      acc += wc * cv[j];
      sw += wc;
    }
  }
  if (sw > 0.0) acc /= sw;
  const uint o = uint(p.y) * uint(u_size.x) + uint(p.x);
  pw[o] = min(1.0, sw);
  pv[o] = acc;
}
