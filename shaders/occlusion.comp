// Stage 4: the pyramidal 8-sector horizon test (see estimate_occlusion in
// include/ssvis/stages.hpp), with the CPU's operations in the same order.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_Z0) readonly buffer Z0 { float z0[]; };
layout(std430, binding = B_ZUP) readonly buffer ZUp { float zup[]; };
layout(std430, binding = B_SRCUP) readonly buffer SrcUp { uint srcup[]; };
layout(std430, binding = B_LEVEL) readonly buffer Level { uint level[]; };
layout(std430, binding = B_MASK) writeonly buffer Mask { uint mask[]; };
layout(std430, binding = B_COUNTERS) buffer Counters { uint counters[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_CAMERA) uniform vec4 u_cam;  // cx - 0.5, cy - 0.5, 1 / fx, 1 / fy
layout(location = U_THRESHOLD) uniform float u_thr8;
layout(location = U_TOP) uniform int u_top;
layout(location = U_LEVEL_SIZE) uniform ivec2 u_level_size[SSVIS_MAX_LEVELS];
layout(location = U_LEVEL_OFFSET) uniform uint u_level_offset[SSVIS_MAX_LEVELS];

shared uint s_removed, s_kept;

void main() {
  if (gl_LocalInvocationIndex == 0u) s_removed = s_kept = 0u;
  barrier();
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x < u_size.x && p.y < u_size.y) {
    const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
    const float zp = z0[i];
    if (!(zp < SSVIS_INF)) {
      mask[i] = MASK_EMPTY;  // background: not tested
    } else {
      precise float px = (float(p.x) - u_cam.x) * u_cam.z * zp;
      precise float py = (float(p.y) - u_cam.y) * u_cam.w * zp;
      precise float il = 1.0 / sqrt(px * px + py * py + zp * zp);
      precise float ex = -px * il, ey = -py * il, ez = -zp * il;
      float sector[8] = float[8](1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0);
      const int l = min(int(level[i]), u_top);
      for (int k = 0; k <= l; ++k) {
        const ivec2 c = p >> k;
        const ivec2 size = u_level_size[k];
        for (int s = 0; s < 8; ++s) {
          const int nx = c.x + kDx[s], ny = c.y + kDy[s];
          if (nx < 0 || ny < 0 || nx >= size.x || ny >= size.y) continue;
          const uint j = uint(ny) * uint(size.x) + uint(nx);
          const float zq = k == 0 ? z0[j] : zup[u_level_offset[k] + j];
          if (!(zq < SSVIS_INF)) continue;
          const uint sq = k == 0 ? (uint(ny) << 16 | uint(nx)) : srcup[u_level_offset[k] + j];
          precise float dx = (float(sq & 0xffffu) - u_cam.x) * u_cam.z * zq - px;
          precise float dy = (float(sq >> 16) - u_cam.y) * u_cam.w * zq - py;
          precise float dz = zq - zp;
          precise float d2 = dx * dx + dy * dy + dz * dz;
          if (!(d2 > 0.0)) continue;  // the same point: no direction
          precise float open = 1.0 - (dx * ex + dy * ey + dz * ez) / sqrt(d2);
          sector[s] = open < sector[s] ? open : sector[s];
        }
      }
      precise float sum = 0.0;
      for (int s = 0; s < 8; ++s) sum += sector[s];
      if (sum < u_thr8) {
        mask[i] = MASK_REMOVED;
        atomicAdd(s_removed, 1u);
      } else {
        mask[i] = MASK_KEPT;
        atomicAdd(s_kept, 1u);
      }
    }
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u) {
    if (s_removed > 0u) atomicAdd(counters[C_REMOVED], s_removed);
    if (s_kept > 0u) atomicAdd(counters[C_KEPT], s_kept);
  }
}
