// Shared by facemap's programs: the pixel -> clip transform and the sRGB output.
// The transform's numbers come from render/mesh.py (the one place that converts
// facemap's image coordinates to GL); the shaders only apply them.

uniform vec4 u_view;        // clip = pixel * u_view.xy + u_view.zw

vec4 to_clip(vec2 pixel) {
    return vec4(pixel * u_view.xy + u_view.zw, 0.0, 1.0);
}

vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

// Colours are computed in linear light; sRGB targets encode on write (GL_FRAMEBUFFER_SRGB).
#ifdef TARGET_ENCODES_SRGB
// Compiled for such a target (render/renderer.py): colours leave as they are.  A compile-time
// choice, not u_encode_srgb's: llvmpipe evaluates both sides of the choice for every pixel, so
// the uniform cost the encode's pow (a third of the face layer) even where it was off.
vec4 output_color(vec3 linear_rgb) {
    return vec4(linear_rgb, 1.0);
}
#else
uniform bool u_encode_srgb; // true when the target does not encode sRGB itself

vec4 output_color(vec3 linear_rgb) {
    return vec4(u_encode_srgb ? srgb_encode(linear_rgb) : linear_rgb, 1.0);
}
#endif
