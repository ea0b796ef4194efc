// The lips' band while a photo's parted lips are pressed together (render/mesh.py lip_press):
// the skin's program (face.glsl) with the pressed-lip texture mixed in.  Drawn instead of
// face.glsl on the band's triangles, and only in frames that press such lips, so the skin's
// program pays nothing for it.
#include "common.glsl"

#ifdef VERTEX_SHADER
in vec2 in_pos;    // node position, image pixels
in vec2 in_uv;     // rest position / photo size
in float in_press; // how far the node's pair of inner lip nodes has closed; 0 for every other node
out vec2 v_uv;
out float v_press;

void main() {
    v_uv = in_uv;
    v_press = in_press;
    gl_Position = to_clip(in_pos);
}
#endif

#ifdef FRAGMENT_SHADER
uniform sampler2D u_photo;    // linear light, as face.glsl samples it
uniform sampler2D u_pressed;  // the mouth box with each lip stretched over its teeth (sRGB8: linear on sampling)
uniform vec4 u_pressed_box;   // x0, y0, w, h of u_pressed in photo pixels
uniform vec2 u_photo_size;    // photo width, height in pixels
in vec2 v_uv;
in float v_press;
out vec4 f_color;

void main() {
    vec2 uv = 1.0 - abs(1.0 - abs(v_uv));  // mirrored past the photo's edge, as face.glsl does
    vec3 c = texture(u_photo, uv).rgb;
    // v_press: 1 at a pressed inner lip node, falling to 0 across the band; the pressed texture is
    // the photo itself but where a lip's band ended in teeth
    vec2 b = (uv * u_photo_size - u_pressed_box.xy) / u_pressed_box.zw;
    c = mix(c, texture(u_pressed, b).rgb, smoothstep(0.0, 0.5, v_press));
    f_color = output_color(c);
}
#endif
