// The mouth interior, drawn on the cavity triangles before the skin (render/mouth.py
// explains the layers and computes every uniform).  Back to front: cavity, tongue and
// lower teeth (on the jaw), upper teeth (on the skull), and over them the lips' rounded corners.
// The teeth layers show the photo's own mouth where the photo has it open (u_mask.r) and
// synthetic teeth and gums elsewhere, tinted from the photo; all colours are linear light.
#include "common.glsl"

#ifdef VERTEX_SHADER
in vec2 in_pos;  // image pixels
out vec2 v_pix;

void main() {
    v_pix = in_pos;
    gl_Position = to_clip(in_pos);
}
#endif

#ifdef FRAGMENT_SHADER
#define LIP_POINTS 17
uniform sampler2D u_photo;
uniform sampler2D u_mask;          // r: photo's opening, g: upper share, b: lower share, a: closed seam
uniform float u_seam_fade;         // 0 at rest .. 1 once the lips have parted
uniform vec4 u_mask_box;           // x0, y0, w, h of u_mask in photo pixels
uniform vec2 u_photo_size;         // photo width, height in pixels
uniform mat3 u_to_rest_upper;      // posed pixel -> rest pixel, upper teeth (skull)
uniform mat3 u_to_rest_lower;      // posed pixel -> rest pixel, lower teeth (jaw)
uniform vec2 u_origin;             // mouth units: m = u_axes * (rest - u_origin) / u_unit
uniform mat2 u_axes;
uniform float u_unit;
uniform vec3 u_mid;                // rest meeting line of the lips: y = c0 + c1 x + c2 x^2
uniform vec2 u_lip_upper[LIP_POINTS];  // posed inner lips in the skull's frame, mouth units
uniform vec2 u_lip_lower[LIP_POINTS];
uniform float u_rest_gap[LIP_POINTS];  // rest inner lips' gap, corner to corner in even steps, mouth units
uniform vec3 u_lip_colour;
uniform vec3 u_teeth_colour;
uniform vec4 u_probe;              // a > 0: paint the whole interior this flat colour (tests, coverage)
in vec2 v_pix;
out vec4 f_color;

vec2 mouth_units(vec2 rest) { return u_axes * (rest - u_origin) / u_unit; }

float lip_y(vec2 pts[LIP_POINTS], float x) {
    // y of a corner-to-corner polyline at x (clamped beyond the corners)
    float y = pts[0].y;
    if (x <= pts[0].x) return pts[0].y;
    for (int i = 1; i < LIP_POINTS; ++i) {
        if (x <= pts[i].x) {
            float t = (x - pts[i - 1].x) / max(pts[i].x - pts[i - 1].x, 1e-6);
            return mix(pts[i - 1].y, pts[i].y, clamp(t, 0.0, 1.0));
        }
        y = pts[i].y;
    }
    return y;
}

// A row of teeth: (coverage of the teeth band, brightness across the teeth) at mouth position m.
// `edges` are the tooth boundaries from the midline out, in mouth units.
float tooth_shade(float ax, float e0, float e1, float e2, float e3, float e4, out float f, out float w) {
    float a = 0.0, b = e0; w = e0;
    if (ax > e0) { a = e0; b = e1; }
    if (ax > e1) { a = e1; b = e2; }
    if (ax > e2) { a = e2; b = e3; }
    if (ax > e3) { a = e3; b = e4; }
    w = b - a;
    f = clamp((ax - a) / max(w, 1e-4), 0.0, 1.0);  // 0..1 across this tooth
    float c = abs(2.0 * f - 1.0);
    return 1.0 - 0.3 * c * c * c;                     // rounded: darker at the sides
}

vec4 over(vec4 front, vec4 back) {  // premultiplied-free "front over back", alpha in .a
    float a = front.a + back.a * (1.0 - front.a);
    vec3 c = (front.rgb * front.a + back.rgb * back.a * (1.0 - front.a)) / max(a, 1e-5);
    return vec4(c, a);
}

// One teeth layer: where the photo's mouth is open (mask.x) its own pixels, in this layer's
// share (mask.y); elsewhere the synthetic row, with its coverage times syn_allowed.
vec4 layer(vec3 syn, float syn_cover, float syn_allowed, vec2 rest, vec2 mask) {
    float a_photo = mask.x * mask.y;
    float a_syn = syn_allowed * syn_cover;
    float a = a_photo + a_syn;
    vec3 c = (a_photo * texture(u_photo, rest / u_photo_size).rgb + a_syn * syn) / max(a, 1e-5);
    return vec4(c, a);
}

vec3 mask_at(vec2 rest) {
    vec2 t = (rest - u_mask_box.xy) / u_mask_box.zw;
    if (any(lessThan(t, vec2(0.0))) || any(greaterThan(t, vec2(1.0)))) return vec3(0.0, 1.0, 1.0);
    vec4 m = texture(u_mask, t);
    return vec3(m.r * (1.0 - m.a * u_seam_fade), m.g, m.b);
}

// The rest lips' gap at the posed position x (mouth units), the posed corners mapped onto the rest ones.
float rest_gap(float x) {
    float xl = u_lip_upper[0].x, xr = u_lip_upper[LIP_POINTS - 1].x;
    float f = clamp((x - xl) / max(xr - xl, 1e-4), 0.0, 1.0) * float(LIP_POINTS - 1);
    int i = int(min(floor(f), float(LIP_POINTS - 2)));
    return mix(u_rest_gap[i], u_rest_gap[i + 1], f - float(i));
}

// Rounded corners: how far the cap reaches in from each corner (mouth units), with the opening up
// to CORNER_LEN; the opening ends CORNER_END of that way in, in a half ellipse as tall as the
// almond where the cap reaches.
#define CORNER_LEN 0.3
#define CORNER_END 0.5

// A mouth drawn wide (a smile, an "ee") stretches its corners thin and pointed: the cap shrinks
// to nothing as the inner corners spread to CORNER_WIDE times their rest distance (a rounded "oo"
// keeps all of it).
#define CORNER_WIDE 1.2
// how far past the photo's rest gap (mouth units) the lips part before synthetic teeth show
#define SLIT_LO 0.03
#define SLIT_HI 0.12

float corner_reach() {
    float h_mid = lip_y(u_lip_lower, 0.0) - lip_y(u_lip_upper, 0.0);
    float wide = 0.5 * (u_lip_upper[LIP_POINTS - 1].x - u_lip_upper[0].x);  // 1 at rest
    float round_share = clamp((CORNER_WIDE - wide) / (CORNER_WIDE - 1.0), 0.0, 1.0);
    // grown with the parting past the photo's own (a parted photo's opening has its own corners)
    float past = h_mid - rest_gap(0.5 * (u_lip_upper[0].x + u_lip_upper[LIP_POINTS - 1].x));
    return min(CORNER_LEN, 1.5 * max(past, 0.0)) * u_seam_fade * round_share;
}

// 1 where the rounded opening's cap covers the pointed end of the inner contours' almond; `side`
// is -1 at the image-left corner, +1 at the right.
float corner_cover(vec2 mu, float du, float dl, float px, out float side) {
    float reach = corner_reach();
    float xl = u_lip_upper[0].x, xr = u_lip_upper[LIP_POINTS - 1].x;
    side = mu.x - xl < xr - mu.x ? -1.0 : 1.0;
    float d = side < 0.0 ? mu.x - xl : xr - mu.x;
    if (reach <= 1e-4 || d >= reach) return 0.0;
    float xj = side < 0.0 ? xl + reach : xr - reach;  // where the cap joins the almond
    float hj = 0.5 * max(lip_y(u_lip_lower, xj) - lip_y(u_lip_upper, xj), 0.0);
    float e = CORNER_END * reach;
    float t = clamp((d - e) / (reach - e), 0.0, 1.0);
    float half_h = hj * sqrt(t * (2.0 - t)) * step(e, d);
    return smoothstep(half_h - px, half_h + px, abs(0.5 * (dl - du)));
}

// The cap's colour: the photo's lips just inside that corner (their own corner shade), the upper
// lip's above the almond's centre line and the lower's below, blended across it, half and half with
// the lips' colour, and darker towards that line, where the lips' inner surfaces turn away.
vec3 corner_lip(float du, float dl, float side, float px) {
    vec2 m = vec2(0.92 * side, 0.0);
    m.y = u_mid.x + u_mid.y * m.x + u_mid.z * m.x * m.x;
    mat2 back = u_unit * transpose(u_axes);  // mouth units -> rest pixels (u_axes is orthonormal)
    vec3 up = texture(u_photo, (u_origin + back * (m - vec2(0.0, 0.08))) / u_photo_size).rgb;
    vec3 lo = texture(u_photo, (u_origin + back * (m + vec2(0.0, 0.08))) / u_photo_size).rgb;
    // half the lips' own colour: a thin corner's samples may fall on the skin beside it
    vec3 c = mix(mix(up, lo, smoothstep(-2.0 * px, 2.0 * px, du - dl)), u_lip_colour, 0.5);
    float t = clamp(min(du, dl) / max(0.5 * (du + dl), 1e-3), 0.0, 1.0);
    return c * mix(0.75, 0.55, t);
}

void main() {
    vec2 ru = (u_to_rest_upper * vec3(v_pix, 1.0)).xy;
    vec2 rl = (u_to_rest_lower * vec3(v_pix, 1.0)).xy;
    vec2 mu = mouth_units(ru);
    vec2 ml = mouth_units(rl);
    float px = fwidth(mu.y) + 1e-4;  // one output pixel in mouth units, for anti-aliased edges

    float mid_u = u_mid.x + u_mid.y * mu.x + u_mid.z * mu.x * mu.x;
    float mid_l = u_mid.x + u_mid.y * ml.x + u_mid.z * ml.x * ml.x;
    float axu = abs(mu.x), axl = abs(ml.x);
    vec3 lip = u_lip_colour, teeth = u_teeth_colour;

    // depth: the interior darkens towards the corners (the cheeks shade it) ...
    float corner_u = 1.0 - 0.6 * smoothstep(0.45, 1.05, axu);
    float corner_l = 1.0 - 0.6 * smoothstep(0.45, 1.05, axl);
    // ... and under the upper lip, above the lower lip
    float du = mu.y - lip_y(u_lip_upper, mu.x);
    float dl = lip_y(u_lip_lower, mu.x) - mu.y;
    float shade = (1.0 - 0.45 * exp(-max(du, 0.0) / 0.07)) * (1.0 - 0.25 * exp(-max(dl, 0.0) / 0.06));

    // cavity: the cheeks' and palate's dark red, lighter near the lips, darkest at the back
    // (never flat black: the inside of a real mouth scatters light from the lips and teeth)
    float open_h = max(du + dl, 1e-3);
    // lips barely parted past their rest gap (a smile moves a closed photo's seam off the skull's
    // frame) show the dark between them, not thin strips of synthetic teeth: the teeth lie deeper,
    // in the lips' shadow, and come into view as the lips part SLIT_LO .. SLIT_HI past the photo's
    float teeth_seen = smoothstep(SLIT_LO, SLIT_HI, open_h - rest_gap(mu.x));
    float depth = clamp(min(du, dl) / (0.35 * open_h + 0.03), 0.0, 1.0);
    vec3 flesh = lip;  // the photo's own hue: a grey photo keeps a grey mouth
    vec4 col = vec4(flesh * mix(0.3, 0.07, sqrt(depth)) * corner_u, 1.0);

    // tongue (on the jaw), behind the lower teeth
    // tongue (on the jaw), behind the lower teeth: a rounded back that shows above them,
    // lit along its top and falling into shade at the sides and towards the throat
    float tongue_top = mid_l - 0.34 + 0.55 * ml.x * ml.x;
    float t_in = smoothstep(tongue_top - 2.0 * px, tongue_top + 2.0 * px, ml.y) * (1.0 - smoothstep(0.7, 0.92, axl));
    float t_light = mix(0.4, 0.8, smoothstep(0.0, 0.12, ml.y - tongue_top)) * (1.0 - 0.35 * axl * axl);
    col = over(vec4(flesh * 0.8 * t_light * corner_l, t_in), col);

    // lower teeth (on the jaw): edge a little behind the upper edge, gums below
    float f, w;
    // (the lower incisors' tips stand a little above the lower lip's rest line, behind the
    // upper teeth at rest, so a dropped jaw shows them, not only the lip's shadow)
    float e_l = mid_l - 0.10 - 0.07 * ml.x * ml.x;
    float sh_l = tooth_shade(axl, 0.24, 0.47, 0.68, 0.86, 1.02, f, w);
    float edge_l = e_l + 0.03 * pow(abs(2.0 * f - 1.0), 2.0);
    float band_l = smoothstep(edge_l - px, edge_l + px, ml.y) * (1.0 - smoothstep(0.86, 1.0, axl));
    float gum_l = smoothstep(e_l + 0.22 - px, e_l + 0.22 + px, ml.y);  // short crowns: no block teeth
    float gap_l = 1.0 - 0.3 * (1.0 - smoothstep(0.0, 2.0 * px / max(w, 1e-3), min(f, 1.0 - f)));
    // the lower teeth sit deeper and in the lower lip's shade: darker, more so towards the gum
    float low_shade = mix(0.82, 0.55, clamp((ml.y - edge_l) / 0.22, 0.0, 1.0));
    vec3 syn_l = mix(teeth * sh_l * gap_l * low_shade, lip * 0.7, gum_l) * corner_l;
    // synthetic lower teeth wherever the photo shows no lower part: they may sit behind its upper teeth
    vec2 k_l = mask_at(rl).rb;
    col = over(layer(syn_l, band_l * teeth_seen, 1.0 - k_l.x * k_l.y, rl, k_l), col);

    // upper teeth (on the skull): incisal edge just below the lips' meeting line, rising
    // towards the corners; gums above the crowns
    float e_u = mid_u + 0.20 - 0.12 * mu.x * mu.x;
    float sh_u = tooth_shade(axu, 0.34, 0.58, 0.77, 0.92, 1.05, f, w);
    float edge_u = e_u - 0.035 * pow(abs(2.0 * f - 1.0), 2.0);
    float band_u = (1.0 - smoothstep(edge_u - px, edge_u + px, mu.y)) * (1.0 - smoothstep(0.9, 1.05, axu));
    float gum_u = 1.0 - smoothstep(e_u - 0.42 - px, e_u - 0.42 + px, mu.y);
    float gap_u = 1.0 - 0.35 * (1.0 - smoothstep(0.0, 2.0 * px / max(w, 1e-3), min(f, 1.0 - f)));
    vec3 syn_u = mix(teeth * sh_u * gap_u, lip * 0.8, gum_u) * corner_u;
    // the synthetic layers get the lip shadows (the photo's own pixels have theirs)
    col.rgb *= shade;
    // synthetic upper teeth only outside the photo's opening and above its split (its own teeth end there)
    vec2 k_u = mask_at(ru).rg;
    col = over(layer(syn_u * shade, band_u * teeth_seen, (1.0 - k_u.x) * k_u.y, ru, k_u), col);
    // rounded corners: the lips are thick where they meet, so a real opening ends in a round cap,
    // not the point where the inner contours cross.  The cap's pixels are the lips' inner surface,
    // in the corner's shade.  Only as the lips part (u_seam_fade): at rest the photo is exact.
    float side;
    float cover = corner_cover(mu, du, dl, px, side);
    col.rgb = mix(col.rgb, corner_lip(du, dl, side, px), cover);
    f_color = output_color(u_probe.a > 0.0 ? u_probe.rgb : col.rgb);
}
#endif
