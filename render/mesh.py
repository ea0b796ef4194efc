"""What the renderer draws, and the one conversion from image pixels to GL.

facemap's coordinates (``facemap.types``): image pixels, x right, y down,
origin at the top-left corner of the top-left pixel.  GL's clip space has y
up and spans [-1, 1] over the viewport; GL framebuffers store row 0 at the
bottom, and ``glReadPixels`` returns row 0 first.  :func:`view` is the only
place that bridges the two; the shaders apply its numbers (``u_view``).

Offscreen targets are drawn "upside down" on purpose: the image's top row goes
to GL row 0, so a plain readback is already top row first, as the photo is,
with no flip copy.  On-screen targets (shown with GL row 0 at the bottom) get
the image's top row at the top.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .scene import Mesh, provider

__all__ = ["View", "view", "letterbox", "MeshData", "build_mesh", "DRAW_ORDER", "PRESS_MIN_GAP"]

#: Layers in drawing order (painter's algorithm, no depth buffer): the mouth
#: interior, then the eyeballs, then the skin on top, so whatever the lids and
#: lips do, what shows through their openings is interior, never a hole.
DRAW_ORDER = ("cavity", "upper_teeth", "lower_teeth", "eyeballs", "skin")
#: Least rest gap of a facing inner lip pair (eye distances) whose pressing recolours teeth in the lip band:
#: lips closed at rest (a seam) have only lip there.
PRESS_MIN_GAP = 0.02


@dataclass(frozen=True)
class View:
    """How an image of ``image_size`` maps onto a target.

    Attributes
    ----------
    viewport : tuple of 4 int
        GL viewport ``(x, y, w, h)`` in target pixels, y counted in GL row order.
    transform : tuple of 4 float
        ``(sx, sy, ox, oy)``: clip = (x * sx + ox, y * sy + oy) for a point (x, y)
        in image pixels.
    covers_target : bool
        Whether the viewport fills the target (no letterbox bars to clear).
    """

    viewport: tuple[int, int, int, int]
    transform: tuple[float, float, float, float]
    covers_target: bool


def letterbox(image_size: tuple[int, int], target_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """The largest rectangle of the image's aspect centred in the target.

    Parameters
    ----------
    image_size, target_size : (width, height)

    Returns
    -------
    (x, y, w, h) : tuple of int
        In target pixels from the top-left corner.
    """
    iw, ih = (int(v) for v in image_size)
    tw, th = (int(v) for v in target_size)
    if min(iw, ih, tw, th) <= 0:
        raise ValueError(f"sizes must be positive, got image {image_size} and target {target_size}")
    s = min(tw / iw, th / ih)
    w = min(tw, max(1, round(iw * s)))
    h = min(th, max(1, round(ih * s)))
    return (tw - w) // 2, (th - h) // 2, w, h


def view(image_size: tuple[int, int], target_size: tuple[int, int], *, on_screen: bool = False) -> View:
    """The image-pixel -> GL mapping for drawing an image into a target, letterboxed.

    Parameters
    ----------
    image_size, target_size : (width, height)
    on_screen : bool
        False (offscreen): the image's top row lands in GL row 0, so a readback
        is top row first.  True (a window): the top row is shown at the top.
    """
    iw, ih = (int(v) for v in image_size)
    tw, th = (int(v) for v in target_size)
    x, y_top, w, h = letterbox((iw, ih), (tw, th))
    if on_screen:
        vp = (x, th - y_top - h, w, h)
        tr = (2.0 / iw, -2.0 / ih, -1.0, 1.0)
    else:
        vp = (x, y_top, w, h)
        tr = (2.0 / iw, 2.0 / ih, -1.0, -1.0)
    return View(viewport=vp, transform=tr, covers_target=(w == tw and h == th))


@dataclass(frozen=True, eq=False)
class MeshData:
    """Static, GPU-ready arrays of one fitted wireframe.

    Attributes
    ----------
    image_size : (width, height)
        The photo's size in pixels.
    rest : ndarray of shape (N, 2), float32
        Rest-pose node positions, pixels.
    uv : ndarray of shape (N, 2), float32
        Photo texture coordinates: rest position / image size (v = 0 at the top row).
    triangles : mapping of str to ndarray of shape (K, 3), uint32
        Node indices of each entry of :data:`DRAW_ORDER`.
    edges : mapping of str to ndarray of shape (E, 2), uint32
        ``skin`` (skin and surround) and ``inner`` (mouth and eyeball layers) edges.
    lip_pairs : tuple of two ndarrays of shape (P,)
        Facing inner upper / lower lip nodes.
    rest_gap : ndarray of shape (P,)
        Their distance at rest, pixels.
    scale : float
        Inter-ocular distance at rest, pixels.
    backdrop : ndarray of shape (8, 2), float32
        Static vertices (drawn after the N nodes) of the ring between the
        border ring's rectangle and the photo's frame: the photo beyond the
        mesh, which never moves (empty area when the border ring is on the
        frame).
    backdrop_triangles : ndarray of shape (K, 3), uint32
        Its triangles, as indices N.. into nodes followed by ``backdrop``.
    lip_band : ndarray of shape (S,), bool
        Over ``triangles["skin"]``: the triangles with a node of ``lip_pairs``.

    A photo's parted lips, pressed together, stretch the lip band's inner
    edge over the seam, and where the photo's opening shows teeth right under
    the lip the band's inner edge often carries some: :meth:`lip_press` says,
    per node, how far each facing pair parted at rest (``PRESS_MIN_GAP`` or
    more) has come together; in a frame that presses such lips the
    ``lip_band`` triangles are drawn by ``shaders/lips.glsl``, which takes
    their texels from the look's pressed-lip texture by that much.
    """

    image_size: tuple[int, int]
    rest: np.ndarray
    uv: np.ndarray
    triangles: Mapping[str, np.ndarray]
    edges: Mapping[str, np.ndarray]
    lip_pairs: tuple[np.ndarray, np.ndarray]
    rest_gap: np.ndarray
    scale: float
    backdrop: np.ndarray
    backdrop_triangles: np.ndarray
    lip_band: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.rest.shape[0])

    def photo_mix(self, nodes: np.ndarray, *, fade: float = 0.03) -> float:
        """How far the inner lips still keep their rest gap, in [0, 1] (the mouth shader's seam fade).

        1 while the inner lips keep their rest gap; falls linearly to 0 as any
        facing pair's gap changes by ``fade`` inter-ocular distances.
        """
        up, lo = self.lip_pairs
        g = np.hypot(*(nodes[lo] - nodes[up]).T)
        change = float(np.abs(g - self.rest_gap).max()) / self.scale if len(g) else 0.0
        return float(np.clip(1.0 - change / fade, 0.0, 1.0))

    def lip_press(self, nodes: np.ndarray) -> np.ndarray | None:
        """How far each inner lip node's pair has closed its rest gap, (N,) float32 in [0, 1]; None if none has.

        A facing pair parted at rest by at least ``PRESS_MIN_GAP`` eye
        distances gets ``smoothstep(1 - gap / rest_gap)`` at both its nodes
        (0 at the rest gap or wider, 1 once they touch); every other node 0.
        """
        up, lo = self.lip_pairs
        keep = self.rest_gap >= PRESS_MIN_GAP * self.scale
        if not keep.any():
            return None
        u, v = up[keep], lo[keep]
        g = np.hypot(*(nodes[v] - nodes[u]).T)
        x = np.clip(1.0 - g / self.rest_gap[keep], 0.0, 1.0)
        if not x.any():
            return None
        out = np.zeros(len(self.rest), np.float32)
        out[u] = out[v] = x * x * (3.0 - 2.0 * x)
        return out


def _edges(tris: np.ndarray) -> np.ndarray:
    if len(tris) == 0:
        return np.zeros((0, 2), np.uint32)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]).astype(np.int64)
    e.sort(axis=1)
    # np.unique(e, axis=0)'s rows in its order, through one sorted key per edge: np.unique would
    # import numpy.ma (about 8 ms of a still) to ask whether the array is masked
    n = int(e.max()) + 1
    key = np.sort(e[:, 0] * n + e[:, 1])
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack([key // n, key % n], axis=1).astype(np.uint32)


def build_mesh(wireframe: Mesh, image_size: tuple[int, int], *, scale: float | None = None) -> MeshData:
    """Arrays for drawing ``wireframe`` (rest pose = its nodes) textured with a photo of ``image_size``.

    ``scale`` is the face's inter-ocular distance at rest (pixels); default the
    registered provider's (:func:`render.scene.provider`).
    """
    wf = wireframe
    w, h = (int(v) for v in image_size)
    if w <= 0 or h <= 0:
        raise ValueError(f"image size must be positive, got {image_size}")
    for name in ("skin", "surround", "mouth_cavity", "upper_teeth", "lower_teeth", "eyeball_l", "eyeball_r"):
        if name not in wf.layers:
            raise ValueError(f"wireframe has no {name!r} layer (known: {', '.join(sorted(wf.layers))})")
    rest = wf.nodes.astype(np.float32)
    uv = (rest / np.array([w, h], np.float32)).astype(np.float32)

    tris = {
        "cavity": wf.layer("mouth_cavity"),
        "upper_teeth": wf.layer("upper_teeth"),
        "lower_teeth": wf.layer("lower_teeth"),
        "eyeballs": np.vstack([wf.layer("eyeball_l"), wf.layer("eyeball_r")]),
        "skin": np.vstack([wf.layer("skin"), wf.layer("surround")]),
    }
    tris = {k: np.ascontiguousarray(v, dtype=np.uint32) for k, v in tris.items()}
    # node masks rather than np.unique (which imports numpy.ma): the same sorted shared nodes
    used = np.zeros((2, len(rest)), bool)
    used[0, np.vstack([tris[k] for k in ("cavity", "upper_teeth", "lower_teeth")])] = True
    used[1, np.vstack([tris["eyeballs"], tris["skin"]])] = True
    shared = np.flatnonzero(used[0] & used[1])
    if len(shared):
        raise ValueError(f"mouth-interior layers share nodes with the skin or eyeballs, e.g. {shared[:5].tolist()}")
    inner = np.vstack([tris[k] for k in DRAW_ORDER if k != "skin"])
    up, lo = wf.group("upper_lip_inner")[1:-1], wf.group("lower_lip_inner")[1:-1]
    rest_gap = np.hypot(*(rest[lo] - rest[up]).T).astype(np.float64)
    backdrop, back_tris = _backdrop(rest[wf.group("border")], (w, h), len(rest))
    on_lip = np.zeros(len(rest), bool)
    on_lip[np.r_[up, lo]] = True
    return MeshData(
        image_size=(w, h), rest=rest, uv=uv, triangles=tris,
        edges={"skin": _edges(tris["skin"]), "inner": _edges(inner)}, lip_pairs=(up, lo),
        rest_gap=rest_gap, scale=float(provider().scale(wf) if scale is None else scale), backdrop=backdrop, backdrop_triangles=back_tris,
        lip_band=on_lip[tris["skin"]].any(axis=1),
    )


def _backdrop(border: np.ndarray, image_size: tuple[int, int], n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The ring between the border ring's rectangle and the photo's frame: 8 vertices, its triangles."""
    w, h = image_size
    bx0, by0 = border.min(axis=0)
    bx1, by1 = border.max(axis=0)
    ox0, oy0, ox1, oy1 = min(0.0, bx0), min(0.0, by0), max(float(w), bx1), max(float(h), by1)
    v = np.array([[ox0, oy0], [ox1, oy0], [ox1, oy1], [ox0, oy1],
                  [bx0, by0], [bx1, by0], [bx1, by1], [bx0, by1]], np.float32)
    quads = [(0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]  # top, right, bottom, left
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    t = np.array(tris, np.int64)
    p = v[t]
    area = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                        - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
    t = t[area > 1e-6]  # a side where the border ring is on the frame has nothing to draw
    return v, np.ascontiguousarray(t + n_nodes, np.uint32).reshape(-1, 3)
