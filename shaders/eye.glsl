// The eyeballs, drawn on their fans before the skin (render/eyes.py explains the layers and
// computes every uniform).  Each pixel is taken back to the eyeball's rest frame; there the
// photo's iris, shifted by the gaze, lies over the whites (the photo's, its iris painted out,
// extended past the rest opening).  With no shift the rest opening shows the photo itself,
// sampled exactly as the skin shader samples it.
#include "common.glsl"

#ifdef VERTEX_SHADER
in vec2 in_pos;   // node position, image pixels
in vec2 in_uv;    // rest position / photo size (as the skin has it)
in vec3 in_rest;  // rest position, image pixels; z: 0 image-left eye, 1 image-right
uniform mat3 u_eye_to_rest[2];  // posed pixel -> rest pixel, per eye (identity at rest)
uniform vec2 u_photo_size;
out vec2 v_rest;
out vec2 v_uv;
flat out int v_eye;

void main() {
    v_eye = int(in_rest.z + 0.5);
    v_rest = (u_eye_to_rest[v_eye] * vec3(in_pos, 1.0)).xy;
    // exactly in_uv where the eye is at rest (v_rest == in_rest): the photo's own pixels
    v_uv = in_uv + (v_rest - in_rest.xy) / u_photo_size;
    gl_Position = to_clip(in_pos);
}
#endif

#ifdef FRAGMENT_SHADER
uniform sampler2D u_photo;
uniform sampler2D u_sclera;      // rgb: whites (iris painted out, extended); a: rest opening
uniform sampler2D u_iris;        // rgb: iris; a: its disc
uniform vec4 u_eye_box[2];       // x0, y0, w, h of each eye's box, photo pixels
uniform float u_atlas_x[2];      // where each box starts in the atlases, texels
uniform vec2 u_atlas_size;
uniform vec2 u_iris_shift[2];    // iris offset, rest pixels
uniform float u_eye_mix[2];      // 0 at rest .. 1 from a pixel of shift on
in vec2 v_rest;
in vec2 v_uv;
flat in int v_eye;
out vec4 f_color;

vec4 layer(sampler2D tex, vec2 rest, vec4 box, float ax) {
    // clamped into this eye's box, half a texel in: never a texel of the other eye
    vec2 q = clamp(rest - box.xy, vec2(0.5), box.zw - 0.5);
    return texture(tex, (q + vec2(ax, 0.0)) / u_atlas_size);
}

void main() {
    vec4 box = u_eye_box[v_eye];
    float ax = u_atlas_x[v_eye];
    vec4 sc = layer(u_sclera, v_rest, box, ax);
    vec4 ir = layer(u_iris, v_rest - u_iris_shift[v_eye], box, ax);
    vec3 eye = mix(sc.rgb, ir.rgb, ir.a);
    vec3 photo = texture(u_photo, v_uv).rgb;
    // outside the rest opening (uncovered by a lifted lid) there is no photo eye: always the layers
    float m = max(u_eye_mix[v_eye], 1.0 - sc.a);
    f_color = output_color(mix(photo, eye, m));
}
#endif
