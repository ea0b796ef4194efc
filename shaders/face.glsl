// Photo-textured layers: the skin (with the surround) and the eyeballs.
// Texture coordinates are the nodes' rest-pose positions in the photo, so the
// rest pose reproduces the photo and a moved node drags its pixels along.
#include "common.glsl"

#ifdef VERTEX_SHADER
in vec2 in_pos;  // node position, image pixels
in vec2 in_uv;   // rest position / photo size
out vec2 v_uv;

void main() {
    v_uv = in_uv;
    gl_Position = to_clip(in_pos);
}
#endif

#ifdef FRAGMENT_SHADER
uniform sampler2D u_photo;  // linear light (16-bit linear here, sRGB8 in the browser): filtered linear
in vec2 v_uv;
out vec4 f_color;

void main() {
    // Past the photo's edge (a close-up's surround reaches beyond it, and motion can pull that part
    // into view) the photo is mirrored at its edge rather than clamped: a reflection of the nearby
    // hair or background instead of streaks of the edge pixels.  Inside [0, 1] this is the identity.
    vec2 uv = 1.0 - abs(1.0 - abs(v_uv));
    f_color = output_color(texture(u_photo, uv).rgb);
}
#endif
