// Stage 5f, push: blend a level with the bilinear (9/3/3/1) interpolation of
// its parents by weight: v = (w v + (1 - w) up(v)) / total, total = w + (1 -
// w) up(w); parents outside the image are dropped and the rest renormalized.
// At level 0 (F_FIRST) the interpolation takes each parent column's two
// rows first (3/4, 1/4), then the two columns, as the CPU's level-0 pass
// (fill_rows.inl, gather_parents_level0 in fill.cpp) does.
layout(local_size_x = SSVIS_LOCAL_2D, local_size_y = SSVIS_LOCAL_2D) in;
layout(std430, binding = B_FILL_W_IN) readonly buffer WIn { float pw[]; };
layout(std430, binding = B_FILL_V_IN) readonly buffer VIn { vec4 pv[]; };
layout(std430, binding = B_FILL_W_OUT) buffer WOut { float cw[]; };
layout(std430, binding = B_FILL_V_OUT) buffer VOut { vec4 cv[]; };
layout(location = U_SIZE) uniform ivec2 u_size;        // the level written
layout(location = U_IN_SIZE) uniform ivec2 u_in_size;  // its parent level
layout(location = U_FLAGS) uniform int u_flags;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= u_size.x || p.y >= u_size.y) return;
  const uint i = uint(p.y) * uint(u_size.x) + uint(p.x);
  const float w0 = cw[i];
  if (w0 >= 1.0) return;
  const int px = p.x >> 1, py = p.y >> 1;
  const int qx = (p.x & 1) != 0 ? px + 1 : px - 1, qy = (p.y & 1) != 0 ? py + 1 : py - 1;
  const int xs[2] = int[2](px, qx), ys[2] = int[2](py, qy);
  const float bw[2] = float[2](0.75, 0.25);
  precise float sb = 0.0, swb = 0.0;
  precise vec4 acc = vec4(0.0);
  if ((u_flags & F_FIRST) != 0) {
    for (int k = 0; k < 2; ++k) {
      if (xs[k] < 0 || xs[k] >= u_in_size.x) continue;
      precise float sbc = 0.0, wc = 0.0;
      precise vec4 u = vec4(0.0);
      for (int j = 0; j < 2; ++j) {
        if (ys[j] < 0 || ys[j] >= u_in_size.y) continue;
        sbc += bw[j];
        const uint pj = uint(ys[j]) * uint(u_in_size.x) + uint(xs[k]);
        const float wp = pw[pj];
        if (wp <= 0.0) continue;
        precise float bwp = bw[j] * wp;
        u += bwp * pv[pj];
        wc += bwp;
      }
      sb += bw[k] * sbc;
      acc += bw[k] * u;
      swb += bw[k] * wc;
    }
  } else {
    for (int j = 0; j < 2; ++j) {
      if (ys[j] < 0 || ys[j] >= u_in_size.y) continue;
      for (int k = 0; k < 2; ++k) {
        if (xs[k] < 0 || xs[k] >= u_in_size.x) continue;
        precise float b = bw[k] * bw[j];
        sb += b;
        const uint pj = uint(ys[j]) * uint(u_in_size.x) + uint(xs[k]);
        const float wp = pw[pj];
        if (wp <= 0.0) continue;
        precise float bwp = b * wp;
        acc += bwp * pv[pj];
        swb += bwp;
      }
    }
  }
  if (!(swb > 0.0)) return;
  precise float wup = swb / sb;
  precise float a = (1.0 - w0) * wup;
  precise float total = w0 + a;
  precise vec4 v = (w0 * cv[i] + (1.0 - w0) * acc / sb) / total;
  cv[i] = v;
  cw[i] = total;
}
