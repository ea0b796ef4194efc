"""The renderer on real OpenGL (EGL, llvmpipe on CPU-only machines): photo fidelity, CPU
reference, golden frames, layers, letterboxing, shaders, contexts."""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROLS, controls
from facemap.rig import POSES, Rig
from render import OffscreenRenderer, Renderer, render_frame
from render.context import bind_default_framebuffer, create_offscreen
from render.errors import GLBackendError, RenderError, ShaderError
from render.mesh import letterbox, view
from render.programs import load_program

pytestmark = pytest.mark.gl

GOLDEN = Path(__file__).parent / "golden"
UPDATE_GOLDEN = os.environ.get("FACEMAP_UPDATE_GOLDEN") == "1"


def rgb_of(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def mad(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean absolute difference of two RGB(A) images in 0-255 units over the RGB channels."""
    d = np.abs(a[..., :3].astype(np.float64) - b[..., :3].astype(np.float64)).mean(axis=2)
    return float(d[mask].mean() if mask is not None else d.mean())


# ---------------------------------------------------------------------- CPU reference

def _to_linear(img_u8: np.ndarray) -> np.ndarray:
    c = img_u8.astype(np.float32) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _to_srgb_u8(lin: np.ndarray) -> np.ndarray:
    c = np.clip(lin, 0, 1)
    return np.round(np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055) * 255).astype(np.uint8)


def cpu_warp(photo_rgb: np.ndarray, rest: np.ndarray, posed: np.ndarray, triangles_in_order) -> np.ndarray:
    """Piecewise-affine warp of the photo by the mesh, painter's order, in linear light.

    Each triangle's pixels (centres inside the posed triangle) sample the photo
    bilinearly through the affine map posed -> rest.  cv2 puts pixel centres at
    integer coordinates, facemap at +0.5: hence the -0.5 shifts.
    """
    h, w = photo_rgb.shape[:2]
    src = _to_linear(photo_rgb)
    out = np.zeros_like(src)
    for tris in triangles_in_order:
        for t in tris:
            d = posed[t].astype(np.float64) - 0.5
            s = rest[t].astype(np.float64) - 0.5
            x0, y0 = np.floor(d.min(axis=0)).astype(int) - 1
            x1, y1 = np.ceil(d.max(axis=0)).astype(int) + 2
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
            if x1 <= x0 or y1 <= y0:
                continue
            m = cv2.getAffineTransform((d - [x0, y0]).astype(np.float32), s.astype(np.float32))
            patch = cv2.warpAffine(src, m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REPLICATE)
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(mask, np.round((d - [x0, y0]) * 16).astype(np.int32), 1, cv2.LINE_8, 4)
            sel = mask.astype(bool)
            out[y0:y1, x0:x1][sel] = patch[sel]
    return _to_srgb_u8(out)


def polygon_mask(points: np.ndarray, shape, dilate: int = 0) -> np.ndarray:
    m = np.zeros(shape[:2], np.uint8)
    cv2.fillPoly(m, [np.round((points - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    if dilate:
        m = cv2.dilate(m, np.ones((2 * dilate + 1, 2 * dilate + 1), np.uint8))
    return m.astype(bool)


# ---------------------------------------------------------------------- fidelity

def test_rest_pose_reproduces_the_photo(gl, astronaut):
    photo, wf = astronaut
    with OffscreenRenderer(photo, wf, context=gl) as r:
        out = r.render()
        assert out.shape == (512, 512, 4) and out.dtype == np.uint8
        assert np.all(out[..., 3] == 255)
        # over the whole image, border ring and surround included
        assert mad(out, rgb_of(photo)) <= 2.0
        # the border band alone (the outer 16 pixels) as well
        band = np.ones((512, 512), bool)
        band[16:-16, 16:-16] = False
        assert mad(out, rgb_of(photo), band) <= 2.0


def test_rest_pose_with_msaa_and_on_every_layer(gl, astronaut_face):
    photo, wf = astronaut_face
    with OffscreenRenderer(photo, wf, msaa=4, context=gl) as r:
        assert mad(r.render(), rgb_of(photo)) <= 2.0


def test_displaced_frame_matches_cpu_reference(gl, astronaut):
    photo, wf = astronaut
    rig = Rig(wf)
    # a pose that moves every part (head roll and shift, smile, half blink) but keeps the lips' gap
    # so the opening shows the photo's own mouth, which the CPU reference can reproduce
    posed = rig.pose(controls(smile=0.8, lip_width=0.3, blink_l=0.6, head_dx=0.15, head_dy=-0.1, head_roll=6))
    with OffscreenRenderer(photo, wf, context=gl) as r:
        out = r.render(posed).copy()
        mix = r.renderer.mesh.photo_mix(posed)
    ref = cpu_warp(rgb_of(photo), wf.nodes, posed,
                   [wf.layer("eyeball_l"), wf.layer("eyeball_r"),
                    np.vstack([wf.layer("skin"), wf.layer("surround")])])
    # the mouth interior blends toward synthetic colours once the lips move; leave its opening out
    mouth = polygon_mask(posed[wf.group("mouth_opening")], out.shape, dilate=2)
    diff = mad(out, ref, ~mouth)
    assert diff <= 1.5, f"mean abs difference {diff:.2f}/255 against the CPU piecewise-affine reference"
    # and the frame really moved: it differs from the photo far more than from the reference
    assert mad(out, rgb_of(photo), ~mouth) > 4 * diff
    assert 0.0 <= mix <= 1.0


def _golden(name: str, frame: np.ndarray) -> None:
    path = GOLDEN / f"{name}.png"
    if UPDATE_GOLDEN:
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), cv2.cvtColor(frame, cv2.COLOR_RGBA2BGR))
        return
    ref = cv2.imread(str(path))
    assert ref is not None, f"{path} missing: run with FACEMAP_UPDATE_GOLDEN=1 to create it"
    ref = cv2.cvtColor(ref, cv2.COLOR_BGR2RGB)
    assert ref.shape[:2] == frame.shape[:2]
    d = np.abs(frame[..., :3].astype(int) - ref.astype(int)).max(axis=2)
    # tolerance: llvmpipe versions may round differently at triangle edges and in the mip chain
    assert d.mean() <= 1.5, f"{name}: mean abs difference {d.mean():.2f}/255 from {path}"
    assert (d > 24).mean() <= 0.005, f"{name}: {100 * (d > 24).mean():.2f}% of pixels differ by >24/255"


@pytest.mark.parametrize("pose", ["jaw-open", "blink"])
def test_golden_frames(gl, astronaut_face, pose):
    photo, wf = astronaut_face
    with OffscreenRenderer(photo, wf, msaa=4, context=gl) as r:
        frame = r.render(Rig(wf).pose(POSES[pose])).copy()
    _golden(pose, frame)


# ---------------------------------------------------------------------- layers

def _render_over_sentinel(gl, r: OffscreenRenderer, nodes) -> np.ndarray:
    """Draw into a target pre-filled with magenta, so any uncovered pixel shows."""
    ctx = gl.ctx
    tex = ctx.texture(r.size, 4)
    fbo = ctx.framebuffer([tex])
    try:
        fbo.use()
        fbo.clear(1.0, 0.0, 1.0, 1.0)
        r.renderer.draw(fbo, nodes, srgb_target=False, clear=False)
        return np.frombuffer(fbo.read(components=4), np.uint8).reshape(r.size[1], r.size[0], 4)
    finally:
        bind_default_framebuffer(ctx)
        fbo.release()
        tex.release()


def test_no_holes_whatever_the_pose(gl, astronaut):
    photo, wf = astronaut
    rig = Rig(wf)
    rng = np.random.default_rng(4)
    poses = [POSES["jaw-open"], POSES["blink"], controls(jaw_open=1, lip_round=1, lower_lip_drop=1),
             controls(head_dx=1, head_dy=-1, head_roll=30, jaw_open=1)]
    lo = np.array([v[1] for v in CONTROLS.values()])
    hi = np.array([v[2] for v in CONTROLS.values()])
    poses += list(rng.uniform(lo, hi, (4, len(lo))).astype(np.float32))
    with OffscreenRenderer(photo, wf, context=gl) as r:
        for c in poses:
            out = _render_over_sentinel(gl, r, rig.pose(c))
            magenta = (out[..., 0] == 255) & (out[..., 1] == 0) & (out[..., 2] == 255)
            assert not magenta.any(), f"{magenta.sum()} uncovered pixels at controls {c}"


def test_open_mouth_shows_interior_not_stretched_lips(gl, astronaut):
    photo, wf = astronaut
    rig = Rig(wf)
    nodes = rig.pose(POSES["jaw-open"])
    with OffscreenRenderer(photo, wf, context=gl) as r:
        out = r.render(nodes).copy()
    opening = polygon_mask(nodes[wf.group("mouth_opening")], out.shape)
    assert opening.sum() > 200
    lum = out[..., :3].astype(float).mean(axis=2)
    # the interior is dark (cavity) with bright teeth along the lips, not the photo's skin tones
    inside = lum[opening]
    skin = lum[polygon_mask(rig.rest[wf.group("cheek_l")], out.shape, dilate=6)]
    assert np.median(skin) > 120
    assert np.median(inside) < 0.5 * np.median(skin)
    assert (inside > 150).mean() > 0.03  # some teeth show
    assert (inside < 0.35 * np.median(skin)).mean() > 0.1  # and a dark cavity behind them


def test_closed_eye_shows_lid_skin_and_eyeball_is_from_the_photo(gl, astronaut):
    photo, wf = astronaut
    rig = Rig(wf)
    with OffscreenRenderer(photo, wf, context=gl) as r:
        open_ = r.render().copy()
        closed = r.render(rig.pose(POSES["blink"])).copy()
    eye = polygon_mask(wf.nodes[wf.group("eye_l_opening")], open_.shape)
    # the open eye is the photo's own eye; closed, the lids' skin covers it
    assert mad(open_, rgb_of(photo), eye) <= 2.0
    assert mad(closed, open_, eye) > 10
    lum_open = open_[..., :3].astype(float).mean(axis=2)[eye]
    lum_closed = closed[..., :3].astype(float).mean(axis=2)[eye]
    iris = lum_open <= np.percentile(lum_open, 20)  # the darkest fifth: iris and pupil
    assert lum_closed[iris].mean() > lum_open[iris].mean() + 20


def test_overlay_draws_lines_over_the_face(gl, astronaut_face):
    photo, wf = astronaut_face
    with OffscreenRenderer(photo, wf, context=gl) as r:
        plain = r.render().copy()
        lines = r.render(overlay=True).copy()
        again = r.render(overlay=False).copy()
    changed = np.abs(lines[..., :3].astype(int) - plain[..., :3].astype(int)).max(axis=2) > 30
    assert 0.02 < changed.mean() < 0.5
    assert lines[changed][:, 1].mean() > lines[changed][:, 0].mean()  # mostly green skin edges
    np.testing.assert_array_equal(again, plain)


# ---------------------------------------------------------------------- sizes, letterbox

def test_letterbox_geometry():
    assert letterbox((512, 512), (640, 360)) == (140, 0, 360, 360)
    assert letterbox((1280, 720), (1280, 720)) == (0, 0, 1280, 720)
    assert letterbox((100, 50), (100, 100)) == (0, 25, 100, 50)
    v = view((100, 50), (100, 100))
    assert v.viewport == (0, 25, 100, 50) and not v.covers_target
    assert view((100, 50), (100, 100), on_screen=True).viewport == (0, 25, 100, 50)
    assert view((100, 50), (100, 110), on_screen=True).viewport[1] == 110 - 30 - 50
    with pytest.raises(ValueError):
        letterbox((0, 10), (10, 10))


def test_other_size_is_scaled_and_letterboxed(gl, astronaut):
    photo, wf = astronaut
    with OffscreenRenderer(photo, wf, size=(640, 360), context=gl) as r:
        out = r.render()
        assert out.shape == (360, 640, 4)
        x, y, w, h = letterbox((512, 512), (640, 360))
        assert np.all(out[:, :x, :3] == 0) and np.all(out[:, x + w:, :3] == 0)
        # the picture area is the photo, downscaled (mipmapped, linear light)
        small = cv2.resize(rgb_of(photo), (w, h), interpolation=cv2.INTER_AREA)
        assert mad(out[y:y + h, x:x + w], small) <= 4.0
    big = render_frame(photo, wf, size=(1920, 1080), context=gl)
    x, y, w, h = letterbox((512, 512), (1920, 1080))
    up = cv2.resize(rgb_of(photo), (w, h), interpolation=cv2.INTER_LINEAR)
    assert mad(big[y:y + h, x:x + w], up) <= 4.0


def _srgb_of(texels: np.ndarray) -> np.ndarray:
    """A 16-bit linear photo (render.renderer.linear_photo) as sRGB8 RGB."""
    return _to_srgb_u8(texels[..., :3] / 65535.0)


def test_linear_photo_keeps_every_srgb_code_and_shrinks_low_passed():
    from render.renderer import linear_photo

    codes = np.zeros((2, 256, 4), np.uint8)
    codes[..., :3] = np.arange(256, dtype=np.uint8)[None, :, None]
    full = linear_photo(codes)
    assert full.dtype == np.uint16 and np.all(full[..., 3] == 65535)
    assert np.array_equal(_srgb_of(full), codes[..., :3])  # back to the same code, all 256
    assert np.all(np.diff(full[0, :, 0].astype(int)) >= 19)  # distinct texels, near black too
    # a one-pixel checkerboard halved: each output pixel covers two black and two white pixels, i.e.
    # half white in linear light (sRGB 188), not the gamma-space mean 128
    check = np.zeros((64, 96, 4), np.uint8)
    check[(np.arange(64)[:, None] + np.arange(96)[None, :]) % 2 == 0, :3] = 255
    half = _srgb_of(linear_photo(check, (48, 32)))
    assert half.shape == (32, 48, 3)
    assert np.all(np.abs(half[2:-2, 2:-2].astype(int) - 188) <= 1)  # (at the border the kernel is cut)
    # at a non-integer scale, one-pixel stripes (above the output's Nyquist) are low-passed, not
    # aliased into coarse stripes: a ripple of at most 0.3-0.7 linear (sRGB 149-218; an area filter's
    # bound), where point sampling keeps 0-1
    stripes = np.zeros((60, 210, 4), np.uint8)
    stripes[:, ::2, :3] = 255
    small = _srgb_of(linear_photo(stripes, (147, 42)))[..., 0].astype(int)
    point = cv2.resize(stripes, (147, 42), interpolation=cv2.INTER_NEAREST)[..., 0].astype(int)
    assert small.min() >= 145 and small.max() <= 222 and point.max() - point.min() == 255
    with pytest.raises(RenderError, match="shrink"):
        linear_photo(check, (97, 10))


def test_shrinking_render_samples_the_shrunk_photo_at_its_texel_centres(gl, astronaut):
    from render.renderer import MIPMAP_BELOW_SCALE, linear_photo

    photo, wf = astronaut
    for size in ((360, 360), (640, 360)):  # scale 0.70, square and letterboxed
        with OffscreenRenderer(photo, wf, size=size, context=gl) as r:
            out = r.render().copy()
            x, y, w, h = r.renderer.view_for(size).viewport
        assert w / photo.shape[1] < MIPMAP_BELOW_SCALE
        want = _srgb_of(linear_photo(cv2.cvtColor(photo, cv2.COLOR_BGR2RGBA), (w, h)))
        got = out[y:y + h, x:x + w]
        # the rest pose, texel for pixel: only the eyes' and mouth's layers (own shaders) may differ
        d = np.abs(got[..., :3].astype(int) - want).max(axis=2)
        assert np.mean(d <= 1) > 0.97 and mad(got, want) <= 0.5, (size, mad(got, want), np.mean(d <= 1))


def test_frames_reuse_their_buffers(gl, astronaut_face):
    photo, wf = astronaut_face
    rig = Rig(wf)
    nodes = rig.pose_many(np.stack([controls(jaw_open=a) for a in np.linspace(0, 1, 8)]))
    with OffscreenRenderer(photo, wf, context=gl) as r:
        first = r.render(nodes[0])
        for k in range(3):
            r.render(nodes[k])
        tracemalloc.start()
        base = tracemalloc.take_snapshot()
        for k in range(200):
            buf = r.render(nodes[k % 8])
        grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(base, "filename"))
        tracemalloc.stop()
        assert buf is first  # read back into one preallocated array
        assert grown < 64 * 1024, f"{grown} bytes allocated over 200 frames"
        out = np.empty_like(first)
        assert r.render(nodes[1], out=out) is out
        with pytest.raises(RenderError):
            r.render(nodes[1], out=np.empty((3, 3, 4), np.uint8))


def test_bad_inputs_raise_clear_errors(gl, astronaut_face):
    photo, wf = astronaut_face
    with pytest.raises(RenderError, match="BGR"):
        OffscreenRenderer(photo.astype(np.float32), wf, context=gl)
    with pytest.raises(RenderError, match="BGR"):
        OffscreenRenderer(photo[..., 0], wf, context=gl)
    with pytest.raises(RenderError, match="size"):
        OffscreenRenderer(photo, wf, size=(0, 10), context=gl)
    with pytest.raises(RenderError, match="msaa"):
        OffscreenRenderer(photo, wf, msaa=3, context=gl)
    with OffscreenRenderer(photo, wf, context=gl) as r:
        with pytest.raises(RenderError, match="shape"):
            r.render(np.zeros((5, 2), np.float32))
        r.render(wf.nodes.astype(np.float64))  # any float dtype is fine
    with pytest.raises(RenderError, match="closed"):
        r.render()


# ---------------------------------------------------------------------- shaders

def test_shader_compile_error_names_file_and_shows_numbered_source(gl, tmp_path):
    src = tmp_path / "broken.glsl"
    src.write_text(
        "// a deliberately broken shader\n"
        "#ifdef VERTEX_SHADER\n"
        "in vec2 in_pos;\n"
        "void main() {\n"
        "    gl_Position = vec4(in_pos, 0.0, 1.0) * undefined_thing;\n"
        "}\n"
        "#endif\n"
        "#ifdef FRAGMENT_SHADER\n"
        "out vec4 f;\n"
        "void main() { f = vec4(1.0); }\n"
        "#endif\n")
    with pytest.raises(ShaderError) as e:
        load_program(gl.ctx, src)
    msg = str(e.value)
    assert str(src) in msg and "vertex shader" in msg and "compile" in msg
    assert "5 |     gl_Position = vec4(in_pos, 0.0, 1.0) * undefined_thing;" in msg
    # the compiler's own line number is the file's (the loader's #line keeps them aligned)
    assert "0:5(" in msg or "0(5)" in msg, msg


def test_shader_include_errors_point_into_the_included_file(gl, tmp_path):
    (tmp_path / "include").mkdir()
    (tmp_path / "include" / "helpers.glsl").write_text("float helper() {\n    return oops;\n}\n")
    src = tmp_path / "main.glsl"
    src.write_text('#include "helpers.glsl"\n#ifdef VERTEX_SHADER\nvoid main() { gl_Position = vec4(helper()); }\n'
                   "#endif\n#ifdef FRAGMENT_SHADER\nout vec4 f;\nvoid main() { f = vec4(1.0); }\n#endif\n")
    with pytest.raises(ShaderError) as e:
        load_program(gl.ctx, src)
    msg = str(e.value)
    assert "helpers.glsl" in msg and "2 |     return oops;" in msg
    assert "1:2(" in msg or "1(2)" in msg, msg


def test_shader_link_error_and_missing_stage(gl, tmp_path):
    src = tmp_path / "mismatch.glsl"
    src.write_text("#ifdef VERTEX_SHADER\nout vec2 v;\nvoid main() { v = vec2(0); gl_Position = vec4(0); }\n#endif\n"
                   "#ifdef FRAGMENT_SHADER\nin vec3 v;\nout vec4 f;\nvoid main() { f = vec4(v, 1.0); }\n#endif\n")
    with pytest.raises(ShaderError, match="mismatch.glsl"):
        load_program(gl.ctx, src)
    only_vs = tmp_path / "half.glsl"
    only_vs.write_text("#ifdef VERTEX_SHADER\nvoid main() { gl_Position = vec4(0); }\n#endif\n")
    with pytest.raises(ShaderError, match="FRAGMENT_SHADER"):
        load_program(gl.ctx, only_vs)
    with pytest.raises(ShaderError, match="cannot read"):
        load_program(gl.ctx, tmp_path / "nope.glsl")


def test_bundled_shaders_compile(gl):
    for name in ("face", "mouth", "lines", "quad"):
        load_program(gl.ctx, name).release()


# ---------------------------------------------------------------------- contexts

def test_osmesa_backend_renders_the_same(astronaut_face, gl_context):
    photo, wf = astronaut_face
    try:
        ctx = create_offscreen("osmesa")
    except GLBackendError as e:
        pytest.skip(str(e))
    try:
        with OffscreenRenderer(photo, wf, context=ctx) as r:
            assert r.backend == "osmesa"
            out = r.render(Rig(wf).pose(POSES["jaw-open"])).copy()
        assert ctx.ctx.error == "GL_NO_ERROR"
    finally:
        ctx.release()
    with OffscreenRenderer(photo, wf, context=gl_context) as r:
        ref = r.render(Rig(wf).pose(POSES["jaw-open"]))
        assert mad(out, ref) < 0.5


def test_backend_choice_and_clear_errors(monkeypatch):
    monkeypatch.setenv("FACEMAP_GL", "vulkan")
    with pytest.raises(GLBackendError, match="egl, osmesa, glfw"):
        create_offscreen()
    # a broken EGL library (glcontext honours this variable) gives the install hint
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL.so.1")
    with pytest.raises(GLBackendError, match="libegl1 libgl1-mesa-dri"):
        create_offscreen("egl")
    from render import context

    if context._glfw_users == 0:  # (glfw checks for a display when it starts, not once running)
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        with pytest.raises(GLBackendError, match="xvfb"):
            create_offscreen("glfw")


def test_env_var_picks_the_backend(monkeypatch, astronaut_face):
    monkeypatch.setenv("FACEMAP_GL", "egl")
    photo, wf = astronaut_face
    with OffscreenRenderer(photo, wf) as r:  # its own context, released on close
        assert r.backend == "egl"
        assert r.render().shape == (256, 256, 4)


def test_renderer_draws_into_any_framebuffer(gl, astronaut_face):
    photo, wf = astronaut_face
    ctx = gl.ctx
    r = Renderer(ctx, photo, wf)
    tex = ctx.texture((256, 256), 4)  # a plain RGBA8 target: the shaders encode sRGB
    fbo = ctx.framebuffer([tex])
    try:
        r.draw(fbo, srgb_target=False)
        out = np.frombuffer(fbo.read(components=4), np.uint8).reshape(256, 256, 4)
        assert mad(out, rgb_of(photo)) <= 2.0
        # the two kinds of target have their own programs (the encode is compiled in): switching
        # back and forth, each target's frame stays the same, and the two agree up to the encoders'
        # rounding, but for the few edge-strip pixels a plain target blends in sRGB rather than linear
        from render.renderer import GL_SRGB8_ALPHA8

        srgb_tex = ctx.texture((256, 256), 4, internal_format=GL_SRGB8_ALPHA8)
        srgb_fbo = ctx.framebuffer([srgb_tex])
        nodes = Rig(wf).pose(POSES["jaw-open"])
        frames = []
        for _ in range(2):
            r.draw(srgb_fbo, nodes, srgb_target=True)
            a = np.frombuffer(srgb_fbo.read(components=4), np.uint8).reshape(256, 256, 4).astype(int)
            r.draw(fbo, nodes, srgb_target=False)
            b = np.frombuffer(fbo.read(components=4), np.uint8).reshape(256, 256, 4).astype(int)
            d = np.abs(a - b)[..., :3].max(axis=2)
            assert mad(a, rgb_of(photo)) > 1.0 and d.mean() < 0.2 and (d > 2).mean() < 0.001
            frames.append((a, b))
        assert all(np.array_equal(x, y) for x, y in zip(*frames))
        srgb_fbo.release()
        srgb_tex.release()
    finally:
        bind_default_framebuffer(ctx)
        fbo.release()
        tex.release()
        r.release()
