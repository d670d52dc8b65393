// Stage 5a, per chunk of points: the albedo of each pixel whose winner lies
// in this chunk, from its packed color (F_COLOR) or its intensity mapped to
// gray, into the rgb of fill level 0 (fill_init adds the depth); with
// F_CARRIED once for all pixels, from the colors or intensities the index
// buffer holds.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_INDEX) readonly buffer Index { uint index[]; };
layout(std430, binding = B_ATTRIB) readonly buffer Attrib { uint attrib[]; };
layout(std430, binding = B_FILL_V_OUT) buffer V0 { vec4 v0[]; };
layout(location = U_SIZE) uniform ivec2 u_size;
layout(location = U_COUNT) uniform uint u_count;
layout(location = U_FIRST) uniform uint u_first;
layout(location = U_FLAGS) uniform int u_flags;
layout(location = U_INTENSITY) uniform vec2 u_intensity;  // min, 1 / (max - min)

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const uint idx = index[i];
  if (idx == SSVIS_NO_POINT) return;
  const bool carried = (u_flags & F_CARRIED) != 0;  // the buffer holds the colors or intensities themselves
  if (!carried && idx - u_first >= u_count) return;
  const uint a = carried ? idx : attrib[idx - u_first];
  if ((u_flags & F_COLOR) != 0) {
    precise vec3 c = vec3(float(a & 0xffu), float((a >> 8) & 0xffu), float((a >> 16) & 0xffu)) / 255.0;
    v0[i].rgb = c;
  } else {
    precise float g = clamp((uintBitsToFloat(a) - u_intensity.x) * u_intensity.y, 0.0, 1.0);
    v0[i].rgb = vec3(g);
  }
}
