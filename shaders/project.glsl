// Shared by the two projection passes: the point's pixel and depth, with
// the operations of src/cpu/project.cpp in the same order (precise: no
// fused multiply-adds), so both backends pick the same pixels.
layout(std430, binding = B_POSITIONS) readonly buffer Positions { float positions[]; };
layout(std430, binding = B_VISIBLE) readonly buffer Visible { uint visible[]; };
layout(std430, binding = B_DEPTH_BITS) buffer DepthBits { uint depth_bits[]; };

layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_COUNT) uniform uint u_count;
layout(location = U_FIRST) uniform uint u_first;
layout(location = U_R) uniform float u_R[9];
layout(location = U_T) uniform vec3 u_t;
layout(location = U_INTRINSICS) uniform vec4 u_k;  // fx, fy, cx, cy
layout(location = U_NEAR) uniform float u_near;

// Pixel index y * W + x of point `i` of this chunk, or SSVIS_NO_POINT when
// it is culled (its batch out of view, behind the near plane, outside the
// image, or not finite); `z` is its depth.
uint project_point(uint i, out float z) {
  if (visible[(u_first + i) / uint(SSVIS_BATCH)] == 0u) return SSVIS_NO_POINT;
  const float px = positions[3u * i], py = positions[3u * i + 1u], pz = positions[3u * i + 2u];
  precise float zz = u_R[6] * px + u_R[7] * py + u_R[8] * pz + u_t.z;
  precise float x = u_R[0] * px + u_R[1] * py + u_R[2] * pz + u_t.x;
  precise float y = u_R[3] * px + u_R[4] * py + u_R[5] * pz + u_t.y;
  precise float inv = 1.0 / zz;
  precise float u = u_k.x * x * inv + u_k.z;
  precise float v = u_k.y * y * inv + u_k.w;
  z = zz;
  // Comparisons are false for NaN, so non-finite points are culled.
  const bool ok = zz > u_near && u >= 0.0 && u < float(u_size.x) && v >= 0.0 && v < float(u_size.y);
  if (!ok) return SSVIS_NO_POINT;
  const int ix = min(int(u), u_size.x - 1), iy = min(int(v), u_size.y - 1);
  return uint(iy) * uint(u_size.x) + uint(ix);
}
