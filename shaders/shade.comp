// Stage 6b: color = background (1 - w) + albedo w k, k the eye-dome factor
// exp(-strength * sum / 8) over the 8 neighbours at the radius (F_EDL) or 1.
// Out: RGBA8, red in the low byte.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_FILLED) readonly buffer Filled { vec4 filled[]; };
layout(std430, binding = B_WEIGHT) readonly buffer Weight { float weight[]; };
layout(std430, binding = B_LOG_DEPTH) readonly buffer LogDepth { float log_depth[]; };
layout(std430, binding = B_COLOR) writeonly buffer Color { uint color[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_FLAGS) uniform int u_flags;
layout(location = U_BACKGROUND) uniform vec3 u_bg;
layout(location = U_EDL) uniform vec2 u_edl;  // strength, radius

uint to8(float v) { return uint(clamp(v * 255.0 + 0.5, 0.0, 255.0)); }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const float w = weight[i];
  precise vec3 c;
  if (!(w > 0.0)) {
    c = u_bg;
  } else {
    precise float k = 1.0;
    if ((u_flags & F_EDL) != 0) {
      const int r = int(u_edl.y);
      const float lz = log_depth[i];
      precise float sum = 0.0;
      for (int s = 0; s < 8; ++s) {
        const int xx = p.x + kDx[s] * r, yy = p.y + kDy[s] * r;
        if (xx < 0 || yy < 0 || xx >= u_size.x || yy >= u_size.y) continue;
        precise float d = lz - log_depth[uint(yy) * uint(u_size.x) + uint(xx)];
        sum += d > 0.0 ? d : 0.0;  // unfilled (NaN) neighbours are far
      }
      k = exp(-u_edl.x * sum / 8.0);
    }
    const vec3 a = filled[i].rgb;
    c = u_bg * (1.0 - w) + a * k * w;
  }
  color[i] = to8(c.r) | to8(c.g) << 8 | to8(c.b) << 16 | 0xff000000u;
}
