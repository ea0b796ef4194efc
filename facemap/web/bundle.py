"""The player's data: one face (photo, mesh, rig, mouth) and the tracks and sounds it plays.

Format choice.  A frame's node positions are exact but big (409 nodes x 2
floats, about 100 kB a second at 30 fps); the control track is a few floats a
frame.  So the page gets the control track and the rig's own fields, and
poses each frame itself with ``facemap.rig.Rig.pose_many``'s formula::

    p = rest + c @ bases + jaw_open**2 * jaw_arc
    p[lid] += blink * psi @ (p[lid_lo] - p[lid_up] - (1 - blink) * g0)   # per eye
    p += lip_close * phi @ (p[pairs_lo] - p[pairs_up] + seal)
    p = turn(p, head_yaw, head_pitch)              # 2.5D on the rig's depth, faded by head_w
    p = head(p, head_dx, head_dy, head_roll)       # rigid, faded by head_w

with every array taken from a live :class:`~facemap.rig.Rig` (nothing copied
as constants), so controls added to the rig come along with their bases.
The rules that combine controls before the fields (a blend driving a shared
muscle) stay in Python: tracks reach the page resolved (:func:`resolve_controls`).
:func:`check_rig_model` poses a few control vectors both ways and refuses a
rig whose formula has grown terms the page does not know.  The mouth
interior's and the eyes' per-frame uniforms (:meth:`facemap.look.mouth.MouthLook.frame_uniforms`,
:meth:`facemap.look.eyes.EyeLook.frame_uniforms`) and the edge strips
(:meth:`render.fringe.Fringe.vertices`) are likewise computed in the page from
the same objects' arrays; the photo beyond the border ring (the mesh's
backdrop) comes as static vertices.

Arrays travel as ``{"dtype", "shape", "z"}``: little-endian bytes, zlib
compressed (the fields are mostly zeros), base64; the page inflates them with
``DecompressionStream``.  Everything is JSON, so the same dict is a kiosk's
``/face.json`` and an export's ``face.js``.
"""

from __future__ import annotations

import base64
import io
import wave
import zlib
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from facemap.rig.control import CONTROL_NAMES, CONTROLS, clip
from facemap.rig import Rig
from facemap.rig.turn import head_shape
from facemap.types import Wireframe

__all__ = ["FaceBundle", "face_bundle", "track_payload", "audio_payload", "encode_array", "decode_array",
           "check_rig_model", "model_pose", "resolve_controls", "wav_bytes", "photo_payload", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_DTYPES = {"f32": "<f4", "f64": "<f8", "u32": "<u4", "i32": "<i4", "u8": "u1", "i16": "<i2"}
# Seed of the seeded mixtures among the control vectors the rig check poses.
_CHECK_SEED = 14


def encode_array(a: np.ndarray, dtype: str) -> dict:
    """``{"dtype", "shape", "z"}``: ``a`` as little-endian ``dtype`` bytes, zlib, base64."""
    arr = np.ascontiguousarray(np.asarray(a).astype(_DTYPES[dtype]))
    return {"dtype": dtype, "shape": list(arr.shape),
            "z": base64.b64encode(zlib.compress(arr.tobytes(), 9)).decode("ascii")}


def decode_array(d: dict) -> np.ndarray:
    """The inverse of :func:`encode_array`."""
    raw = zlib.decompress(base64.b64decode(d["z"]))
    return np.frombuffer(raw, _DTYPES[d["dtype"]]).reshape(d["shape"])


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v, np.float64).ravel()]


def photo_payload(photo_bgr: np.ndarray, source: bytes | None = None) -> tuple[str, bytes]:
    """(MIME type, bytes) of the photo as the page gets it.

    The photo file's own bytes when they decode to the pixels the renderer
    got (a JPEG or PNG without rotation: the smallest faithful form), else a
    PNG of the pixels (lossless, whatever the file was: a rotated JPEG, a
    TIFF, 16-bit ...).
    """
    h, w = photo_bgr.shape[:2]
    if source:
        kind = "image/jpeg" if source[:3] == b"\xff\xd8\xff" else "image/png" \
            if source[:8] == b"\x89PNG\r\n\x1a\n" else None
        if kind is not None:
            dec = cv2.imdecode(np.frombuffer(source, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
            # a browser may decode a JPEG a level off here and there; a rotated or converted one differs a lot
            if dec is not None and dec.shape == photo_bgr.shape and \
                    float(np.abs(dec.astype(np.int16) - photo_bgr).mean()) < 1.0:
                return kind, bytes(source)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(photo_bgr), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:  # pragma: no cover - OpenCV always writes PNG
        raise ValueError(f"cannot encode the {w}x{h} photo as PNG")
    return "image/png", buf.tobytes()


def model_pose(rig_data: dict, controls: np.ndarray) -> np.ndarray:
    """Pose (F, N, 2) float64 of resolved controls (:func:`resolve_controls`) from the exported rig
    arrays: the formula ``player.js`` runs.

    Used by :func:`check_rig_model` to prove the export complete; the page's
    own JavaScript is tested against ``Rig.pose_many`` in the browser.
    """
    a = {k: decode_array(v) if isinstance(v, dict) and "z" in v else v for k, v in rig_data.items()}
    c = np.clip(np.asarray(controls, np.float32), np.array(a["lo"], np.float32), np.array(a["hi"], np.float32))
    c = c.astype(np.float64)
    n = a["rest"].shape[0]
    p = a["rest"][None].astype(np.float64) + (c @ a["bases"].astype(np.float64)).reshape(len(c), n, 2)
    jaw = c[:, a["jaw_open"]]
    p += (jaw * jaw)[:, None, None] * a["jaw_arc"]
    for lid in rig_data["lid_close"]:
        lc = {k: decode_array(v) if isinstance(v, dict) else v for k, v in lid.items()}
        b = c[:, lc["blink"]]
        delta = p[:, lc["lo"]] - p[:, lc["up"]] - (1.0 - b)[:, None, None] * lc["g0"]
        p[:, lc["nodes"]] += b[:, None, None] * np.einsum("np,fpd->fnd", lc["psi"].astype(np.float64), delta)
    gap = p[:, a["pairs_lo"]] - p[:, a["pairs_up"]] + a["seal"]
    p += c[:, a["lip_close"], None, None] * np.einsum("np,fpd->fnd", a["phi"].astype(np.float64), gap)
    h = a["head"]
    u, v, lim, pivot = np.array(h["u"]), np.array(h["v"]), h["limit"], np.array(h["pivot"])
    tn = a["turn"]
    yaw = np.deg2rad(tn["limit"] * c[:, tn["yaw"]])[:, None]
    pitch = np.deg2rad(tn["limit"] * c[:, tn["pitch"]])[:, None]
    if np.any(yaw) or np.any(pitch):  # facemap.rig.turn: (u, z) about a vertical axis, then (v, z)
        q = (p - np.array(tn["origin"])) / h["scale"]
        fa, fb = q @ u, q @ v
        ha, hb, v0, rad, nu, nv, su, sv, nose, rk = tn["shape"]
        teeth = [decode_array(t["nodes"]) for t in tn["teeth"]]
        pull = (1.0 + np.sqrt((fa / ha) ** 2 + ((fb - v0) / hb) ** 2) ** rk) ** (-1.0 / rk)  # head_clamp
        for i in teeth:
            pull[:, i] = 1.0
        fa, fb = fa * pull, v0 + (fb - v0) * pull
        z = rad * (1.0 / np.sqrt(1.0 + (fa / ha) ** 2 + ((fb - v0) / hb) ** 2) - 1.0)
        z = z + nose * np.exp(-0.5 * (((fa - nu) / su) ** 2 + ((fb - nv) / sv) ** 2))
        for i, t in zip(teeth, tn["teeth"]):
            k = t["plane"]
            z[:, i] = fa[:, i] * k[0] + fb[:, i] * k[1] + k[2]
        lever = z + tn["axis"]
        fa1 = fa * np.cos(yaw) + lever * np.sin(yaw)
        lever1 = lever * np.cos(yaw) - fa * np.sin(yaw)
        fb1 = tn["pivot_v"] + (fb - tn["pivot_v"]) * np.cos(pitch) + lever1 * np.sin(pitch)
        w = a["head_w"][None]
        p = p + h["scale"] * ((w * (fa1 - fa))[..., None] * u + (w * (fb1 - fb))[..., None] * v)
    t = lim * h["scale"] * (c[:, h["dx"], None] * u + c[:, h["dy"], None] * v)
    ang = (lim * np.deg2rad(c[:, h["roll"]]))[:, None] * a["head_w"][None]
    cs, sn = np.cos(ang), np.sin(ang)
    q = p - pivot
    out = np.empty_like(p)
    out[..., 0] = cs * q[..., 0] - sn * q[..., 1]
    out[..., 1] = sn * q[..., 0] + cs * q[..., 1]
    return out + pivot + a["head_w"][None, :, None] * t[:, None, :]


def resolve_controls(rig: Rig, controls: np.ndarray, *, per_vector: bool = False) -> np.ndarray:
    """Control vectors (F, C) as ``Rig.pose_many`` feeds its fields: clipped, and with the blends'
    shares moved onto the muscles they share (surprise drops the jaw ...: ``Rig._shared_muscles``).

    ``pose_many`` applies that to a whole batch when any vector in it has a blend (a video's frames
    are one batch); with ``per_vector`` each vector is resolved as ``Rig.pose`` would (the kiosk).
    The page gets its tracks resolved, so it poses with the fields alone and every rule the rig
    has for combining controls stays in one place, the rig.
    """
    from facemap import rig as rig_module

    c = clip(np.asarray(controls, np.float32))
    fn = getattr(rig, "_shared_muscles", None)
    shared_from = getattr(rig_module, "_SHARED_FROM", None)
    if fn is None or shared_from is None:
        return c
    has = np.any(c[:, shared_from], axis=1)
    if per_vector:
        if np.any(has):
            c[has] = fn(c[has])
    elif np.any(has):
        c = fn(c)
    return np.asarray(c, np.float32)


def _check_vectors() -> np.ndarray:
    lo = np.array([CONTROLS[n][1] for n in CONTROL_NAMES], np.float32)
    hi = np.array([CONTROLS[n][2] for n in CONTROL_NAMES], np.float32)
    rows = [np.zeros(len(lo), np.float32)]
    for k in range(len(lo)):
        for x in (lo[k], hi[k]):
            r = np.zeros(len(lo), np.float32)
            r[k] = x
            rows.append(r)
    for k in range(len(lo)):  # every pair at its tops: the terms that couple two controls
        for j in range(k + 1, len(lo)):
            r = np.zeros(len(lo), np.float32)
            r[k], r[j] = hi[k], hi[j]
            rows.append(r)
    rng = np.random.default_rng(_CHECK_SEED)
    rows += list(rng.uniform(lo, hi, (16, len(lo))).astype(np.float32))
    return np.stack(rows)


def check_rig_model(rig: Rig, rig_data: dict, *, tol_px: float = 1e-3) -> None:
    """``ValueError`` unless :func:`model_pose` of the resolved controls reproduces ``rig.pose_many``
    (every control alone at both ends, every pair at its tops, mixtures) within ``tol_px`` pixels:
    the rig grew a term the page lacks."""
    c = _check_vectors()
    # one vector at a time: pose_many resolves a batch as a whole (resolve_controls)
    want = np.stack([rig.pose_many(row[None])[0] for row in c]).astype(np.float64)
    got = model_pose(rig_data, resolve_controls(rig, c, per_vector=True))
    err = np.abs(got - want).max(axis=(1, 2))
    bad = np.flatnonzero(err > tol_px)
    if len(bad):
        k = int(bad[0])
        names = [f"{n}={c[k, i]:g}" for i, n in enumerate(CONTROL_NAMES) if c[k, i] != 0] or ["rest"]
        raise ValueError(f"the browser player cannot pose this rig: at {', '.join(names)} its formula is "
                         f"{err[k]:.3g} px off Rig.pose_many (the rig has a term facemap.web does not export)")


def _rig_data(rig: Rig) -> dict:
    # The rig's own arrays (see the module docstring); private attributes on purpose: the page
    # must run the rig's numbers, not a copy of its constants.
    names = list(CONTROL_NAMES)
    idx = {n: i for i, n in enumerate(names)}
    fr = rig.frame
    data = {
        "names": names,
        "lo": [float(CONTROLS[n][1]) for n in names],
        "hi": [float(CONTROLS[n][2]) for n in names],
        "neutral": [float(CONTROLS[n][0]) for n in names],
        "rest": encode_array(rig.rest, "f32"),
        "bases": encode_array(rig._bases, "f32"),  # (C, 2N): every control's linear field
        "jaw_open": idx["jaw_open"],
        "jaw_arc": encode_array(rig._jaw_arc, "f32"),
        "lip_close": idx["lip_close"],
        "phi": encode_array(rig._phi, "f32"),
        "pairs_up": encode_array(rig._pairs_up, "i32"),
        "pairs_lo": encode_array(rig._pairs_lo, "i32"),
        "seal": encode_array(rig._seal, "f32"),
        "head_w": encode_array(rig._head_w, "f64"),
        "head": {"dx": idx["head_dx"], "dy": idx["head_dy"], "roll": idx["head_roll"],
                 "limit": float(rig.head_limit), "scale": float(fr.scale), "u": _floats(fr.u), "v": _floats(fr.v),
                 "pivot": _floats(rig._pivot)},
        # the turn's generic head (facemap.rig.turn), its depth taken where each node is posed
        "turn": {"yaw": idx["head_yaw"], "pitch": idx["head_pitch"], "limit": float(rig.turn_limit),
                 "origin": _floats(fr.origin), "axis": float(rig.config.turn_depth),
                 "pivot_v": float(rig.config.head_roll_pivot),
                 "shape": head_shape(rig._nose_tip, rig.config.nose_depth),
                 "teeth": [{"nodes": encode_array(i, "i32"), "plane": _floats(k)} for i, k in rig._teeth_planes]},
        "lid_close": [],
    }
    # blinks close whatever lid gap the other controls left (a bilinear term, like lip_close)
    for side, (up, lo, nodes, psi, g0) in sorted(getattr(rig, "_lid_close", {}).items()):
        data["lid_close"].append({"blink": idx[f"blink_{side}"], "up": encode_array(up, "i32"),
                                  "lo": encode_array(lo, "i32"), "nodes": encode_array(nodes, "i32"),
                                  "psi": encode_array(psi, "f32"), "g0": encode_array(g0, "f32")})
    return data


@dataclass(frozen=True, eq=False)
class FaceBundle:
    """A face as the page gets it.

    Attributes
    ----------
    data : dict
        JSON-ready (see the module docstring): ``image`` (size, MIME type,
        base64 bytes), ``mesh``, ``mouth``, ``fringe``, ``rig``.
    photo_bytes : int
        Size of the embedded photo, bytes (before base64).
    """

    data: dict
    photo_bytes: int


def face_bundle(photo_bgr: np.ndarray, wireframe: Wireframe, *, rig: Rig | None = None,
                photo_source: bytes | None = None) -> FaceBundle:
    """Everything the page needs to draw and pose one fitted face.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
        The photo as the renderer got it (BGR).
    wireframe : Wireframe
        Fitted to it, surround tiled (as ``render.renderer.Renderer`` takes it).
    rig : Rig, optional
        Built from ``wireframe`` (default: built now).
    photo_source : bytes, optional
        The photo file's bytes, embedded as they are when they decode to ``photo_bgr``.

    Raises
    ------
    ValueError
        The wireframe lacks a layer or group the renderer needs, or the rig
        has a term the page cannot reproduce (:func:`check_rig_model`).
    """
    from render.fringe import build_fringe
    from render.mesh import PRESS_MIN_GAP, build_mesh
    from facemap.look.mouth import mouth_look
    from render.renderer import MIPMAP_BELOW_SCALE

    photo = np.ascontiguousarray(photo_bgr)
    if photo.dtype != np.uint8 or photo.ndim != 3 or photo.shape[2] != 3:
        raise ValueError(f"photo must be an (H, W, 3) uint8 BGR array, got {photo.shape} {photo.dtype}")
    h, w = photo.shape[:2]
    rig = rig or Rig(wireframe)
    m = build_mesh(wireframe, (w, h))
    mo = mouth_look(photo, wireframe)
    fr = build_fringe(wireframe, (w, h))
    mime, img = photo_payload(photo, photo_source)
    rig_data = _rig_data(rig)
    check_rig_model(rig, rig_data)
    idx, prev, nxt = fr._idx  # the strip's per-vertex node, previous and next contour node
    eyes = _eyes(photo, wireframe, m)
    # the photo beyond the border ring, where the renderer has it (static vertices after the nodes)
    backdrop = np.asarray(getattr(m, "backdrop", np.zeros((0, 2))), np.float32).reshape(-1, 2)
    back_tris = np.asarray(getattr(m, "backdrop_triangles", np.zeros((0, 3))), np.uint32).reshape(-1, 3)
    # the eyeballs are a layer of their own where the renderer has facemap.look.eyes, else part of the photo's
    photo_layers = [back_tris, m.triangles["skin"]] if eyes is not None else [m.triangles["eyeballs"],
                                                                                m.triangles["skin"]]
    band = m.lip_band
    data: dict[str, Any] = {
        "version": FORMAT_VERSION,
        "image": {"width": w, "height": h, "mime": mime, "base64": base64.b64encode(img).decode("ascii")},
        "mesh": {
            "rest": encode_array(m.rest, "f32"),
            "uv": encode_array(m.uv, "f32"),
            "mouth_tris": encode_array(m.triangles["cavity"], "u32"),
            "photo_tris": encode_array(np.vstack(photo_layers), "u32"),
            # a frame that presses parted lips draws the lips' band apart (render.renderer, shaders/lips.glsl)
            "photo_tris_but_lips": encode_array(np.vstack(photo_layers[:-1] + [m.triangles["skin"][~band]]), "u32"),
            "lip_tris": encode_array(m.triangles["skin"][band], "u32"),
            "backdrop": encode_array(backdrop, "f32"),
            "backdrop_uv": encode_array(backdrop / np.array([w, h], np.float32), "f32"),
            "lip_up": encode_array(m.lip_pairs[0], "i32"),
            "lip_lo": encode_array(m.lip_pairs[1], "i32"),
            "rest_gap": encode_array(m.rest_gap, "f64"),
            "scale": float(m.scale),
            "press_min_gap": float(PRESS_MIN_GAP),
            "mipmap_below": float(MIPMAP_BELOW_SCALE),
        },
        "mouth": {
            "box": [int(v) for v in mo.box],
            "mask": encode_array(mo.mask, "u8"),
            "pressed": None if mo.pressed is None else encode_array(mo.pressed, "u8"),
            "origin": _floats(mo.origin), "axes": _floats(mo.axes), "unit": float(mo.unit), "mid": _floats(mo.mid),
            "lip_colour": _floats(mo.colours["lip"]), "teeth_colour": _floats(mo.colours["teeth"]),
            "upper_idx": encode_array(mo.upper_idx, "i32"), "lower_idx": encode_array(mo.lower_idx, "i32"),
            "pinv_upper": encode_array(mo._pinv_upper, "f64"), "pinv_lower": encode_array(mo._pinv_lower, "f64"),
            "lip_upper": encode_array(mo.lip_upper, "i32"), "lip_lower": encode_array(mo.lip_lower, "i32"),
            "w_upper": encode_array(mo._w_upper, "f64"), "w_lower": encode_array(mo._w_lower, "f64"),
            "rest_gap": encode_array(mo._rest_gap, "f32"),
        },
        "fringe": {
            "idx": encode_array(idx, "i32"), "prev": encode_array(prev, "i32"), "next": encode_array(nxt, "i32"),
            "rest_at": encode_array(fr._rest_at, "f64"),
            "uv": encode_array(fr.uv, "f32"), "tris": encode_array(fr.triangles, "u32"),
        },
        "rig": rig_data,
        "eyes": eyes,
    }
    return FaceBundle(data=data, photo_bytes=len(img))


def _eyes(photo: np.ndarray, wireframe: Wireframe, mesh) -> dict | None:
    """The eyeballs' layers and rest frames (``facemap.look.eyes``), or None where the renderer draws the
    eyeballs with the photo (no ``facemap.look.eyes``)."""
    try:
        from facemap.look.eyes import eye_look
    except ImportError:
        return None
    from facemap.mapping.iris import irises_for

    ey = eye_look(photo, wireframe, irises_for(photo, wireframe))
    n = mesh.n_nodes
    rest = np.zeros((n, 3), np.float32)  # the eye shader's in_rest: rest position and which eye
    rest[:, :2] = mesh.rest
    rest[np.unique(wireframe.layer("eyeball_r")), 2] = 1.0
    return {
        "tris": encode_array(mesh.triangles["eyeballs"], "u32"),
        "in_rest": encode_array(rest, "f32"),
        "boxes": _floats(ey.boxes), "atlas_x": _floats(ey.atlas_x), "atlas_size": list(ey.atlas_size),
        "sclera": encode_array(ey.sclera, "u8"), "iris": encode_array(ey.iris, "u8"),
        "radius": [float(i.radius) for i in ey.irises], "centre": [int(c) for c in ey.centre],
        "rigid": [encode_array(r, "i32") for r in ey.rigid],
        "pinv": [encode_array(pv, "f64") for pv in ey._pinv],  # least-squares fits against the rest
        "rest": encode_array(ey.rest, "f64"),
    }


def track_payload(times_ms: np.ndarray, values: np.ndarray, names: tuple[str, ...] = CONTROL_NAMES) -> dict:
    """A control track for the page: ``times`` (F,) whole ms, ``values`` (F, C) float32, column ``names``.

    The page samples it as ``facemap.speech.ControlTrack.sample`` does
    (linear between samples, the ends held) and rounds to float32 before
    posing, as ``Rig.pose_many`` does.
    """
    t = np.asarray(times_ms)
    v = np.asarray(values, np.float32)
    if t.ndim != 1 or v.shape != (t.size, len(names)):
        raise ValueError(f"track times (F,) and values (F, {len(names)}) expected, got {t.shape} and {v.shape}")
    return {"names": list(names), "times": encode_array(t, "i32"), "values": encode_array(v, "f32"),
            "end_ms": int(t[-1])}


def wav_bytes(samples: np.ndarray, sample_rate: int) -> bytes:
    """Mono int16 samples as a WAV file (what ``decodeAudioData`` and the page's own reader take)."""
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sample_rate))
        w.writeframes(np.ascontiguousarray(np.asarray(samples, np.int16).reshape(-1)).tobytes())
    return buf.getvalue()


def audio_payload(samples: np.ndarray, sample_rate: int) -> tuple[str, bytes]:
    """(MIME type, bytes) of mono int16 speech for ``decodeAudioData``: lossless FLAC (about half a
    WAV's size), or a WAV file where ffmpeg cannot encode it."""
    wav = wav_bytes(samples, sample_rate)
    try:
        import subprocess

        from facemap.video.export import ffmpeg_exe

        r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-f", "wav", "-i", "pipe:0",
                            "-c:a", "flac", "-compression_level", "8", "-f", "flac", "pipe:1"],
                           input=wav, capture_output=True, timeout=120)
        if r.returncode == 0 and r.stdout[:4] == b"fLaC":
            return "audio/flac", r.stdout
    except (OSError, ImportError, subprocess.SubprocessError):
        pass
    return "audio/wav", wav
