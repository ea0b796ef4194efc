"""Draw a posed face into a framebuffer; knows nothing of windows or files.

Per photo (once): the photo as a linear-light texture (16-bit RGBA, so
filtering happens in linear light and nothing decodes sRGB per texel) at its
own size or, when the output is smaller than the photo, shrunk to the output's
scale (:func:`linear_photo`); one static vertex
buffer of texture coordinates (the rest-pose positions); one index buffer per
layer group; the mouth interior's mask and colours measured on the photo
(:mod:`facemap.look.mouth`).  Per frame: the node positions go into one dynamic
vertex buffer (N x 2 float32, written in place) and four draw calls paint,
back to front, the mouth interior (on the cavity triangles: cavity, tongue,
teeth from the photo or synthesized), the eyeballs (the photo's iris moved by
the gaze over its whites, :mod:`facemap.look.eyes`), the skin with the surround and,
once the face moves, the anti-aliasing strips along the lip and lid openings
(:mod:`render.fringe`).
"""

from __future__ import annotations


from dataclasses import dataclass

import cv2
import moderngl
import numpy as np

from .errors import RenderError
from .fringe import Fringe, build_fringe
from .mesh import MeshData, View, build_mesh, view
from .programs import load_program
from .scene import EyeLook, Look, Mesh, MouthLook, provider

__all__ = ["Renderer", "FrameState", "photo_to_rgba", "photo_filter", "linear_photo", "GL_SRGB8_ALPHA8",
           "GL_FRAMEBUFFER_SRGB"]

GL_SRGB8_ALPHA8 = 0x8C43
GL_FRAMEBUFFER_SRGB = 0x8DB9
#: Texture unit of the pressed lips' texture (0: photo, 1: mouth mask, 2-3: the eyes' layers)
PRESSED_UNIT = 5

# Overlay colours, linear RGB.
_EDGE_COLOURS = {"skin": (0.05, 0.85, 0.15), "inner": (0.95, 0.45, 0.02)}


#: Below this output scale (output pixels per photo pixel) the photo is sampled shrunk to the output's
#: scale (:func:`linear_photo`; the browser samples it through mipmaps instead).
MIPMAP_BELOW_SCALE = 0.9

# sRGB code value -> linear light, the exact transfer function (IEC 61966-2-1)
_C = np.arange(256, dtype=np.float64) / 255.0
_SRGB_TO_LINEAR = np.where(_C <= 0.04045, _C / 12.92, ((_C + 0.055) / 1.055) ** 2.4).astype(np.float32)
_SRGB_TO_U16 = np.rint(_SRGB_TO_LINEAR.astype(np.float64) * 65535.0).astype(np.uint16)
del _C
# per channel of an RGBA photo: sRGB to linear 16 bits, and any alpha to opaque (cv2.LUT's (1, 256, 4) table)
_RGBA_TO_U16 = np.empty((1, 256, 4), np.uint16)
_RGBA_TO_U16[0, :, :3] = _SRGB_TO_U16[:, None]
_RGBA_TO_U16[0, :, 3] = 65535


def photo_filter(scale: float) -> tuple[int, int]:
    """The (min, mag) filter of the photo texture the renderer samples at ``scale`` output pixels per photo pixel.

    Bilinear at every scale: at about full size and above the photo itself (the
    mip level would be 0 almost everywhere), below :data:`MIPMAP_BELOW_SCALE`
    the photo shrunk to the output's scale (:func:`linear_photo`), whose texels
    are then output pixels.  The small regions the pose compresses (a closing
    lid, pressed lips) sample bilinearly, which is invisible.  Not trilinear
    through mipmaps: on a software GL (llvmpipe) the per-pixel mip level and
    the second level's four texels cost about half the face layer.
    """
    return moderngl.LINEAR, moderngl.LINEAR


def linear_photo(rgba: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
    """An sRGB RGBA photo in linear light, 16 bits a channel, shrunk to ``size`` if given.

    The renderer's photo texture.  Linear 16-bit texels rather than sRGB8:
    filtered in linear light either way, but a software GL (llvmpipe) then
    decodes no sRGB for each of the four texels of every pixel (about a fifth
    of the face layer at 1280x720).  16 bits keep every sRGB step apart (the
    smallest, near black, is 19 of them).

    The shrink's filter is Pillow's antialiased bicubic (Keys' cubic, a =
    -0.5, its support widened by the shrink factor): on a zone plate shrunk
    720 -> 512 it leaves less aliasing above the output's Nyquist than the
    GL's trilinear mipmaps (rms 0.096 against 0.102, linear light) and keeps
    more contrast below it (0.40 against 0.27 at 0.3-0.45 cycles a pixel; an
    area filter keeps 0.35 but aliases more, 0.119).  Drawn at the scale it
    was made for, its texel centres fall on the output's pixel centres, so
    the rest pose shows this filtered photo and bilinear sampling blurs no
    further.

    Parameters
    ----------
    rgba : ndarray of shape (H, W, 4), uint8
        sRGB-encoded colour; alpha is made opaque.
    size : (width, height), optional
        At most the photo's size; default the photo's own.

    Returns
    -------
    ndarray of shape (height, width, 4), uint16
        Linear light times 65535.
    """
    h0, w0 = rgba.shape[:2]
    w, h = (w0, h0) if size is None else (int(v) for v in size)
    if not (0 < w <= w0 and 0 < h <= h0):
        raise RenderError(f"cannot shrink a {w0}x{h0} photo to {w}x{h}")
    if (w, h) == (w0, h0):  # OpenCV's table look-up: the same texels as numpy's indexing, 6x faster
        return cv2.LUT(np.ascontiguousarray(rgba), _RGBA_TO_U16)
    out = np.empty((h, w, 4), np.uint16)
    out[..., 3] = 65535
    lin = _SRGB_TO_LINEAR[rgba[..., :3]]
    from PIL import Image  # here: a still at the photo's size does not import Pillow

    small = np.empty((h, w, 3), np.float32)
    for c in range(3):  # Pillow resamples 32-bit float images one channel at a time
        small[..., c] = np.asarray(Image.fromarray(np.ascontiguousarray(lin[..., c]), "F").resize(
            (w, h), Image.Resampling.BICUBIC))
    np.clip(small, 0.0, 1.0, out=small)  # the cubic's negative lobes overshoot at hard edges
    out[..., :3] = np.rint(small * 65535.0)
    return out


def photo_to_rgba(photo: np.ndarray) -> np.ndarray:
    """Check an (H, W, 3) uint8 BGR photo and return it as contiguous (H, W, 4) RGBA."""
    a = np.asarray(photo)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise RenderError(f"photo must be an (H, W, 3) uint8 BGR array, got {a.shape} {a.dtype}")
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise RenderError(f"photo is too small: {a.shape[1]}x{a.shape[0]}")
    return cv2.cvtColor(a, cv2.COLOR_BGR2RGBA)


@dataclass(frozen=True, eq=False)
class FrameState:
    """One frame's per-frame inputs besides the nodes (:meth:`Renderer.frame_state`).

    Attributes
    ----------
    mouth : dict
        The mouth program's uniforms (``u_seam_fade`` included).
    eyes : dict
        The eye program's uniforms.
    fringe : ndarray of shape (V, 3), float32
        The edge strips' vertices: x, y (photo pixels) and alpha.
    press : ndarray of shape (N,), float32, or None
        :meth:`render.mesh.MeshData.lip_press` of the nodes (None: no lips pressed).
    """

    mouth: dict
    eyes: dict
    fringe: np.ndarray
    press: np.ndarray | None = None


class _Layers:
    """One set of the renderer's programs (by name) and vertex arrays (by layer), and the view they were last given."""

    __slots__ = ("progs", "vaos", "view")

    def __init__(self, progs: dict, vaos: dict) -> None:  # programs untyped: uniforms are looked up by name
        self.progs = progs
        self.vaos = vaos
        self.view: tuple | None = None


class Renderer:
    """Draws one photo's face, posed by node positions, into any framebuffer.

    Parameters
    ----------
    ctx : moderngl.Context
        Current while constructing and drawing.
    photo : ndarray of shape (H, W, 3), uint8
        The photo, **BGR** (OpenCV's channel order), top row first.  Converted
        to RGBA and uploaded once.
    wireframe : render.scene.Mesh
        Fitted to the photo (pixels, e.g. a ``facemap.types.Wireframe``); its nodes are the rest pose and give the
        texture coordinates.  The surround should reach the image border
        (:func:`facemap.wireframe.retile_surround`) so the skin covers the frame.
    irises : ndarray of shape (2, 3), optional
        Per eye the iris centre (x, y) and radius, photo pixels, for the eye
        look (:func:`facemap.look.eyes.eye_look`; ``facemap.mapping.iris.irises_for``
        finds them); None: the darkest disc in each eye.
    look : render.scene.Look, optional
        The mouth's and eyes' arrays measured on the photo; default: the
        registered provider's (:func:`render.scene.provider`, ``facemap.look``).

    Notes
    -----
    All GL objects are made here and reused; :meth:`draw` only writes the
    node positions and a few uniforms.  Call :meth:`release` when done.
    """

    def __init__(self, ctx: moderngl.Context, photo: np.ndarray, wireframe: Mesh, *,
                 irises: np.ndarray | None = None, look: Look | None = None) -> None:
        self.ctx = ctx
        rgba = photo_to_rgba(photo)
        h, w = rgba.shape[:2]
        self.image_size = (w, h)
        limit = ctx.info.get("GL_MAX_TEXTURE_SIZE", 8192)
        if max(w, h) > limit:
            raise RenderError(f"photo {w}x{h} exceeds this GL's texture size limit {limit}")
        if look is None:
            look = provider().look(np.asarray(photo), wireframe, irises)
        self.mesh: MeshData = build_mesh(wireframe, (w, h), scale=look.scale)
        self.mouth: MouthLook = look.mouth
        self.eyes: EyeLook = look.eyes
        self.fringe: Fringe = build_fringe(wireframe, (w, h))
        self._wireframe = wireframe
        self._objects: list = []
        try:
            self._build(rgba)
        except BaseException:
            self.release()
            raise

    def _keep(self, obj):
        self._objects.append(obj)
        return obj

    def _build(self, rgba: np.ndarray) -> None:
        ctx, m, keep = self.ctx, self.mesh, self._keep
        w, h = self.image_size
        # the photo textures, made on first use (_photo_for): at the photo's size, and shrunk to the
        # last viewport that shrinks it
        self._rgba = rgba
        self._photos: dict[str, tuple[tuple[int, int], moderngl.Texture]] = {}
        mo = self.mouth
        bx, by, bw, bh = mo.box
        self.mouth_mask = keep(ctx.texture((bw, bh), 4, np.ascontiguousarray(mo.mask).tobytes(), alignment=1))
        self.mouth_mask.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.mouth_mask.repeat_x = self.mouth_mask.repeat_y = False

        # the pressed lips' texture (MouthLook.pressed; a texel of nothing when the photo's lips are closed)
        pressed = getattr(mo, "pressed", None)
        self._presses = pressed is not None  # without the texture the lips' band stays the photo's
        if pressed is None:
            pressed = np.zeros((1, 1, 4), np.uint8)
        ph, pw = pressed.shape[:2]
        self.pressed_texture = keep(ctx.texture((pw, ph), 4, np.ascontiguousarray(pressed).tobytes(),
                                                internal_format=GL_SRGB8_ALPHA8, alignment=1))
        self.pressed_texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.pressed_texture.repeat_x = self.pressed_texture.repeat_y = False

        # the eyes' layers (facemap/look/eyes.py), sRGB like the photo so they filter in linear light
        ey = self.eyes
        self.eye_textures = []
        for unit, data in enumerate((ey.sclera, ey.iris), start=2):
            tex = keep(ctx.texture(ey.atlas_size, 4, np.ascontiguousarray(data).tobytes(),
                                   internal_format=GL_SRGB8_ALPHA8, alignment=1))
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            self.eye_textures.append((unit, tex))

        # Three draw calls a frame for the face (a software GL pays per call): the mouth interior,
        # the eyeballs (their own shader: the gaze moves the iris) and the photo-textured skin,
        # in painter's order; a frame that presses parted lips draws the lips' band in a fourth.
        n = m.n_nodes
        # the nodes, then the backdrop's static vertices (never rewritten: a frame writes N nodes)
        self._pos = keep(ctx.buffer(reserve=(n + len(m.backdrop)) * 8, dynamic=True))
        self._pos.write(np.vstack([m.rest, m.backdrop]).astype(np.float32).tobytes())
        back_uv = m.backdrop / np.array(m.image_size, np.float32)
        self._static = keep(ctx.buffer(np.vstack([m.uv, back_uv]).astype(np.float32).tobytes()))
        # how far each parted inner lip node's pair has closed (MeshData.lip_press), for the lips' program
        self._press = keep(ctx.buffer(reserve=n * 4, dynamic=True))
        # the interior is drawn on the cavity fan, which rides on the lips and so always covers
        # their opening; the teeth groups are rigid reference nodes for the shader's maps
        mouth = m.triangles["cavity"]
        eyes = m.triangles["eyeballs"]
        photo = np.vstack([m.backdrop_triangles, m.triangles["skin"]])
        # a frame that presses parted lips draws the lips' band with its own program (shaders/lips.glsl)
        photo_but_lips = np.vstack([m.backdrop_triangles, m.triangles["skin"][~m.lip_band]])
        self._lip_ibo = keep(ctx.buffer(np.ascontiguousarray(m.triangles["skin"][m.lip_band], np.uint32).tobytes()))
        self._lip_count = int(m.lip_band.sum()) * 3
        self._lip_sets: dict[bool, tuple] = {}  # (program, vertex array) per target kind, made on first use
        # per node: rest position (pixels, exact) and which eye, for the eye shader's rest frame
        eye_attr = np.zeros((n, 3), np.float32)
        eye_attr[:, :2] = m.rest
        eye_attr[self._wireframe.layer("eyeball_r").ravel(), 2] = 1.0
        self._eye_static = keep(ctx.buffer(eye_attr.tobytes()))
        # (vertex array, program, attributes, index buffer): made once per program set (_layers)
        self._geometry: list[tuple[str, str, list, moderngl.Buffer]] = []
        self._counts: dict[str, int] = {}
        for name, prog, tris, static in (
                ("mouth", "mouth", mouth, []),
                ("eyes", "eye", eyes, [(self._static, "2f", "in_uv"), (self._eye_static, "3f", "in_rest")]),
                ("photo", "face", photo, [(self._static, "2f", "in_uv")]),
                ("photo_but_lips", "face", photo_but_lips, [(self._static, "2f", "in_uv")])):
            ibo = keep(ctx.buffer(np.ascontiguousarray(tris, np.uint32).tobytes()))
            self._geometry.append((name, prog, [(self._pos, "2f", "in_pos")] + static, ibo))
            self._counts[name] = tris.size
        for name, edges in m.edges.items():
            ibo = keep(ctx.buffer(edges.tobytes()))
            self._geometry.append(("edges_" + name, "lines", [(self._pos, "2f", "in_pos")], ibo))
            self._counts["edges_" + name] = edges.size
        # the edge strips: positions and alpha rewritten each frame, texture coordinates fixed
        fr = self.fringe
        self._fringe_pos = keep(ctx.buffer(reserve=fr.n_vertices * 12, dynamic=True))
        fringe_uv = keep(ctx.buffer(fr.uv.tobytes()))
        fringe_ibo = keep(ctx.buffer(fr.triangles.tobytes()))
        self._geometry.append(("fringe", "fringe", [(self._fringe_pos, "2f 1f", "in_pos", "in_alpha"),
                                                    (fringe_uv, "2f", "in_uv")], fringe_ibo))
        self._counts["fringe"] = fr.triangles.size
        self._sets: dict[bool, _Layers] = {}
        self._layers(True)  # offscreen targets encode sRGB; a window's set is made on its first frame
        self._pos_scratch = np.empty((n, 2), np.float32)
        self._state: tuple | None = None
        self._views: dict[tuple, View] = {}

    def _layers(self, srgb_target: bool) -> "_Layers":
        """The programs and vertex arrays for targets that encode sRGB on write, or for those that do not.

        Two sets, since the choice is compiled in (``TARGET_ENCODES_SRGB`` in
        ``shaders/include/common.glsl``): a software GL would pay the shader's
        encode on every pixel of an sRGB target if a uniform chose it.
        """
        got = self._sets.get(srgb_target)
        if got is not None:
            return got
        ctx, keep = self.ctx, self._keep
        defines = {"TARGET_ENCODES_SRGB": 1} if srgb_target else None
        progs = {name: keep(load_program(ctx, name, defines=defines))
                 for name in ("face", "mouth", "lines", "fringe", "eye")}
        if not srgb_target:
            for p in progs.values():
                p["u_encode_srgb"].value = True
        for name in ("face", "mouth", "fringe", "eye"):
            progs[name]["u_photo"].value = 0
        w, h = self.image_size
        ey, mo = self.eyes, self.mouth
        pe = progs["eye"]
        pe["u_sclera"].value, pe["u_iris"].value = (unit for unit, _ in self.eye_textures)
        pe["u_photo_size"].value = (float(w), float(h))
        pe["u_atlas_size"].value = tuple(float(v) for v in ey.atlas_size)
        pe["u_eye_box"].write(np.ascontiguousarray(ey.boxes, np.float32).tobytes())
        pe["u_atlas_x"].write(np.ascontiguousarray(ey.atlas_x, np.float32).tobytes())
        pm = progs["mouth"]
        pm["u_mask"].value = 1
        pm["u_mask_box"].value = tuple(float(v) for v in mo.box)
        pm["u_photo_size"].value = (float(w), float(h))
        pm["u_origin"].value = tuple(float(v) for v in mo.origin)
        pm["u_axes"].value = tuple(float(v) for v in mo.axes.T.ravel())  # GL matrices are column-major
        pm["u_unit"].value = float(mo.unit)
        pm["u_mid"].value = tuple(float(v) for v in mo.mid)
        pm["u_lip_colour"].value = tuple(float(v) for v in mo.colours["lip"])
        pm["u_teeth_colour"].value = tuple(float(v) for v in mo.colours["teeth"])
        vaos = {name: keep(ctx.vertex_array(progs[prog], attrs, index_buffer=ibo, index_element_size=4))
                for name, prog, attrs, ibo in self._geometry}
        got = self._sets[srgb_target] = _Layers(progs, vaos)
        return got

    def _lips(self, srgb_target: bool) -> tuple:
        """(program, vertex array) of the pressed lips' band (shaders/lips.glsl), made on the first frame
        that presses parted lips: most videos never do, and a still never pays its compile."""
        got = self._lip_sets.get(srgb_target)
        if got is not None:
            return got
        ctx, keep = self.ctx, self._keep
        prog = keep(load_program(ctx, "lips", defines={"TARGET_ENCODES_SRGB": 1} if srgb_target else None))
        if not srgb_target:
            prog["u_encode_srgb"].value = True
        prog["u_photo"].value = 0
        prog["u_pressed"].value = PRESSED_UNIT
        prog["u_pressed_box"].value = tuple(float(v) for v in self.mouth.box)
        prog["u_photo_size"].value = tuple(float(v) for v in self.image_size)
        vao = keep(ctx.vertex_array(prog, [(self._pos, "2f", "in_pos"), (self._static, "2f", "in_uv"),
                                           (self._press, "1f", "in_press")],
                                    index_buffer=self._lip_ibo, index_element_size=4))
        got = self._lip_sets[srgb_target] = (prog, vao)
        return got

    # ------------------------------------------------------------------ frame

    def view_for(self, target_size: tuple[int, int], *, on_screen: bool = False) -> View:
        """The letterboxed mapping of this photo onto a target of ``target_size``."""
        return view(self.image_size, target_size, on_screen=on_screen)

    def draw(self, target: moderngl.Framebuffer, nodes: np.ndarray | None = None, *,
             size: tuple[int, int] | None = None, on_screen: bool = False, srgb_target: bool = True,
             overlay: bool = False, clear: bool | None = None,
             interior_probe: tuple[float, float, float] | None = None) -> None:
        """Draw the face posed at ``nodes`` into ``target``.

        Parameters
        ----------
        target : moderngl.Framebuffer
            Any framebuffer of this context (an FBO, or ``ctx.screen``).
        nodes : ndarray of shape (N, 2), optional
            Node positions in photo pixels; the rest pose if omitted.
        size : (width, height), optional
            Target size in pixels (default ``target.size``; pass the window's
            framebuffer size for a resized window).
        on_screen : bool
            Orientation (see :func:`render.mesh.view`): False puts the photo's
            top row in GL row 0, so a readback is top row first.
        srgb_target : bool
            True if the target's colour buffer is sRGB (SRGB8_ALPHA8): the GL then
            encodes on write (GL_FRAMEBUFFER_SRGB).  False: the shaders encode.
        overlay : bool
            Draw the mesh edges over the face.
        clear : bool, optional
            Clear to black first; default: only when letterbox bars show.
        interior_probe : (r, g, b), optional
            Paint the mouth interior in this flat linear colour: two frames with
            different probes differ exactly where the interior shows.
        """
        ctx, m = self.ctx, self.mesh
        if nodes is None:
            pos = m.rest
        else:
            pos = np.asarray(nodes)
            if pos.shape != (m.n_nodes, 2):
                raise RenderError(f"nodes must have shape ({m.n_nodes}, 2), got {pos.shape}")
            if pos.dtype != np.float32 or not pos.flags.c_contiguous:
                np.copyto(self._pos_scratch, pos, casting="same_kind")
                pos = self._pos_scratch
        self._pos.write(pos)
        w, h = size if size is not None else target.size
        wh = (int(w), int(h))
        vw = self._views.get((wh, on_screen))
        if vw is None:
            vw = self._views[(wh, on_screen)] = self.view_for(wh, on_screen=on_screen)

        target.use()
        if clear or (clear is None and not vw.covers_target):
            ctx.viewport = (0, 0, wh[0], wh[1])
            target.clear(0.0, 0.0, 0.0, 1.0, viewport=(0, 0, wh[0], wh[1]))
        ctx.viewport = vw.viewport
        ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        if srgb_target:
            ctx.enable_direct(GL_FRAMEBUFFER_SRGB)
        else:
            ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
        ls = self._layers(srgb_target)
        progs, vaos = ls.progs, ls.vaos
        if vw.transform != ls.view:
            for p in progs.values():
                p["u_view"].value = vw.transform
            ls.view = vw.transform

        self._photo_for(vw).use(0)
        self.mouth_mask.use(1)
        self.pressed_texture.use(PRESSED_UNIT)
        progs["mouth"]["u_probe"].value = (0.0, 0.0, 0.0, 0.0) if interior_probe is None else (
            *(float(v) for v in interior_probe), 1.0)
        state = self.frame_state(pos, self.image_size[0] / vw.viewport[2])
        for name, value in state.mouth.items():
            uni = progs["mouth"][name]
            if isinstance(value, np.ndarray):
                uni.write(value.tobytes())
            else:
                uni.value = value
        vaos["mouth"].render(moderngl.TRIANGLES, vertices=self._counts["mouth"])
        for unit, tex in self.eye_textures:
            tex.use(unit)
        for name, value in state.eyes.items():
            progs["eye"][name].write(value.tobytes())
        vaos["eyes"].render(moderngl.TRIANGLES, vertices=self._counts["eyes"])
        if state.press is None:
            vaos["photo"].render(moderngl.TRIANGLES, vertices=self._counts["photo"])
        else:
            self._press.write(state.press)
            vaos["photo_but_lips"].render(moderngl.TRIANGLES, vertices=self._counts["photo_but_lips"])
            lip_prog, lip_vao = self._lips(srgb_target)
            lip_prog["u_view"].value = vw.transform
            lip_vao.render(moderngl.TRIANGLES, vertices=self._lip_count)
        if nodes is not None:  # at rest the strips are fully transparent: skip them
            self._fringe_pos.write(state.fringe)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            vaos["fringe"].render(moderngl.TRIANGLES, vertices=self._counts["fringe"])
            ctx.disable(moderngl.BLEND)
        if overlay:
            for name in ("inner", "skin"):
                progs["lines"]["u_color"].value = _EDGE_COLOURS[name]
                vaos["edges_" + name].render(moderngl.LINES, vertices=self._counts["edges_" + name])

    def _photo_for(self, vw: View) -> moderngl.Texture:
        """The photo texture to sample in viewport ``vw``: at the photo's size, or shrunk to the viewport."""
        size = (int(vw.viewport[2]), int(vw.viewport[3]))
        iw, ih = self.image_size
        if size[0] / iw >= MIPMAP_BELOW_SCALE or size[0] > iw or size[1] > ih:
            kind, size = "full", (iw, ih)
        else:
            kind = "shrunk"
        got = self._photos.get(kind)
        if got is not None and got[0] == size:
            return got[1]
        tex = self.ctx.texture(size, 4, linear_photo(self._rgba, size).tobytes(), dtype="nu2", alignment=2)
        tex.filter = photo_filter(size[0] / iw)
        tex.repeat_x = tex.repeat_y = False  # the border ring may reach past the image edge
        if got is not None:  # one shrunk copy at a time (a resized window makes many)
            self._objects.remove(got[1])
            got[1].release()
        self._photos[kind] = (size, self._keep(tex))
        return tex

    def frame_state(self, pos: np.ndarray, pixel: float) -> "FrameState":
        """What a frame's programs get besides the node positions, for nodes ``pos`` (N, 2).

        ``pixel`` is one target pixel in photo pixels (the edge strips' width).
        The last result is kept: :class:`render.dirty.Damage` asks for the
        frame's state before :meth:`draw` draws it, and both get one computation.
        """
        pos = np.ascontiguousarray(pos, np.float32)
        key = (pos.tobytes(), float(pixel))
        if self._state is not None and self._state[0] == key:
            return self._state[1]
        mouth = self.mouth.frame_uniforms(pos)
        # a closed photo's lip seam gives way to the synthetic interior over the lips' first
        # 0.02 eye distances of parting: smoothly (zero slope at rest), so a frame is a
        # continuous function of the controls and a tiny motion changes next to nothing
        x = 1.0 - self.mesh.photo_mix(pos, fade=0.02)
        mouth["u_seam_fade"] = x * x * (3.0 - 2.0 * x)
        fringe = self.fringe.vertices(pos, pixel).copy()
        press = self.mesh.lip_press(pos) if self._presses else None
        if press is not None:
            # the seam's strips would carry the photo's opening edge (teeth) over pressed lips, where
            # both sides are skin and nothing aliases: they fade as the lips close
            k = self.fringe.n_vertices // 2
            keep = 1.0 - press[self.fringe.nodes]
            fringe[:k, 2] *= keep
        state = FrameState(mouth=mouth, eyes=self.eyes.frame_uniforms(pos), fringe=fringe, press=press)
        self._state = (key, state)
        return state

    def release(self) -> None:
        """Free every GL object this renderer made (its context must be current)."""
        while self._objects:
            obj = self._objects.pop()
            try:
                obj.release()
            except Exception:  # a dead context already freed it
                pass
