// Stage 6a (eye-dome lighting): log2 of each filled depth, NaN where unfilled.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_FILLED) readonly buffer Filled { vec4 filled[]; };
layout(std430, binding = B_LOG_DEPTH) writeonly buffer LogDepth { float log_depth[]; };
layout(location = U_SIZE) uniform ivec2 u_size;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const float z = filled[i].a;
  log_depth[i] = z > 0.0 ? log2(z) : SSVIS_NAN;
}
