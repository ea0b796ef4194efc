// Anti-aliased edges of the skin's openings (render/fringe.py): a thin strip over each
// lip and lid contour, textured with the skin beside it, alpha = the skin's coverage.
// Drawn after the skin with alpha blending.
#include "common.glsl"

#ifdef VERTEX_SHADER
in vec2 in_pos;    // image pixels
in float in_alpha; // 1 half a pixel inside the skin, 0 half a pixel into the hole
in vec2 in_uv;     // the photo just inside the skin
out vec2 v_uv;
out float v_alpha;

void main() {
    v_uv = in_uv;
    v_alpha = in_alpha;
    gl_Position = to_clip(in_pos);
}
#endif

#ifdef FRAGMENT_SHADER
uniform sampler2D u_photo;
in vec2 v_uv;
in float v_alpha;
out vec4 f_color;

void main() {
    f_color = vec4(output_color(texture(u_photo, v_uv).rgb).rgb, v_alpha);
}
#endif
