// Stage 5g: the filled image: weight min(1, w) and (albedo, depth), or 0
// where the weight is 0 or the background test says background (an empty
// pixel with fewer than U_SECTORS of 8 of its inside sectors closed).
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_FILL_W_IN) readonly buffer W0 { float w0[]; };
layout(std430, binding = B_FILL_V_IN) readonly buffer V0 { vec4 v0[]; };
layout(std430, binding = B_MASK) readonly buffer Mask { uint mask[]; };
layout(std430, binding = B_CLOSED) readonly buffer Closed { uint closed[]; };
layout(std430, binding = B_FILLED) writeonly buffer Filled { vec4 filled[]; };
layout(std430, binding = B_WEIGHT) writeonly buffer Weight { float weight[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_IN_SIZE) uniform ivec2 u_top_size;  // top occupancy level
layout(location = U_TOP) uniform int u_top;
layout(location = U_SECTORS) uniform int u_sectors;     // 0: no background test

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  bool background = false;
  if (u_sectors > 0 && mask[i] == MASK_EMPTY) {
    // Sectors whose cell on the top level leaves the image are not counted.
    const ivec2 t = p >> u_top;
    uint inside = 0xffu;
    if (t.x == 0) inside &= ~0xc1u;                // sectors 0, 6, 7 (left)
    if (t.x == u_top_size.x - 1) inside &= ~0x1cu; // 2, 3, 4 (right)
    if (t.y == 0) inside &= ~0x07u;                // 0, 1, 2 (up)
    if (t.y == u_top_size.y - 1) inside &= ~0x70u; // 4, 5, 6 (down)
    const uint c = closed[i] & inside;
    background = 8 * bitCount(c) < u_sectors * bitCount(inside);
  }
  const float w = w0[i];
  if (!(w > 0.0) || background) {
    weight[i] = 0.0;
    filled[i] = vec4(0.0);
  } else {
    weight[i] = min(1.0, w);
    filled[i] = v0[i];
  }
}
