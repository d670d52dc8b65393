// Stage 1c: each pixel's winner into the point depth and pyramid level 0
// (+inf where no point); counts the pixels that hold a point.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_DEPTH_BITS) readonly buffer DepthBits { uint depth_bits[]; };
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_POINT_DEPTH) writeonly buffer PointDepth { float point_depth[]; };
layout(std430, binding = B_Z0) writeonly buffer Z0 { float z0[]; };
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };
layout(location = U_SIZE) uniform ivec2 u_size;

shared uint s_pixels;

void main() {
  if (gl_LocalInvocationIndex == 0u) s_pixels = 0u;
  barrier();
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x < u_size.x && p.y < u_size.y) {
    const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
    if (index[i] == SSVIS_NO_POINT) {
      point_depth[i] = 0.0;
      z0[i] = SSVIS_INF;
    } else {
      const float z = uintBitsToFloat(depth_bits[i]);
      point_depth[i] = z;
      z0[i] = z;
      atomicAdd(s_pixels, 1u);
    }
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u && s_pixels > 0u) atomicAdd(counters[C_PIXELS], s_pixels);
}
