// Stage 5b: fill level 0: weight 1 and (albedo, depth) at kept pixels, 0
// elsewhere; occupancy (any projected point, kept or removed) for the
// background test. Without F_COLOR and the albedo pass (no colors, no
// intensity) the albedo is a light gray.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_MASK) readonly buffer Mask { uint mask[]; };
layout(std430, binding = B_POINT_DEPTH) readonly buffer PointDepth { float point_depth[]; };
layout(std430, binding = B_FILL_W_OUT) writeonly buffer W0 { float w0[]; };
layout(std430, binding = B_FILL_V_OUT) buffer V0 { vec4 v0[]; };
layout(std430, binding = B_OCC_OUT) writeonly buffer Occ0 { uint occ0[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_FLAGS) uniform int u_flags;  // F_COLOR: albedo from the albedo pass

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const uint m = mask[i];
  occ0[i] = m != MASK_EMPTY ? 1u : 0u;
  if (m == MASK_KEPT) {
    const vec3 a = (u_flags & F_COLOR) != 0 ? v0[i].rgb : vec3(0.8);
    w0[i] = 1.0;
    v0[i] = vec4(a, point_depth[i]);
  } else {
    w0[i] = 0.0;
    v0[i] = vec4(0.0);
  }
}
