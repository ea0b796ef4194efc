"""Renderer benchmark: frames per second against this GL's fill-rate ceiling, and memory.

For each size (512x512, 1280x720, 1920x1080) the photo is the astronaut
(``skimage.data.astronaut()``) scaled to the frame height and widened to the
frame's aspect, with the template wireframe placed on the face, so frames are
drawn at the photo's own resolution, as a video export does.  Each row times
a sequence of varied poses (jaw, lips, blinks, head motion; node positions
re-uploaded every frame):

* ``render``: draw + ``ctx.finish()``;
* ``render+readback``: draw + read the RGBA frame into a preallocated array;
* with and without 4x MSAA;
* ``dirty``: the frames as a video export makes them (:mod:`render.frames`):
  drawn and read back only where they differ from the rest frame, as RGBA
  and as I420 (``dirty_yuv``; beside ``readback_yuv``, a full frame converted
  to I420 on the CPU), with the share of the frame that is drawn;
* ``ceiling``: one full-frame textured quad sampling the same sRGB photo
  texture (same sampler state as the renderer at 1:1, see
  ``render.renderer.photo_filter``) into the same sRGB target, with the same
  readback: what this GL can possibly do per frame at that size.

The face's surround is tiled as a fitted face's is (the border ring near the
face, :data:`facemap.wireframe.SURROUND_REACH`).  ``--window`` also times a
glfw window (under its own Xvfb when there is no display) at 1280x720 and
1920x1080: draw + swap + finish per frame, redrawing what changed (the
default) and whole.  Ends with one JSON line ``{"fps": {size: ...},
"ceiling_fps": {size: ...}, "dirty_fps": {...}, "dirty_share": {...}}``
(render + readback, no MSAA; ``"window_fps"`` with ``--window``).  ``--memory`` also renders 10,000 frames and
reports the growth of resident memory.

Run: ``python bench/render.py [--seconds 3] [--memory [--frames 10000]] [--backend egl]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
# this file is bench/render.py: keep `import render` from importing it instead of the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from facemap.rig.control import controls  # noqa: E402
from facemap.rig import Rig  # noqa: E402
from facemap.wireframe import SURROUND_REACH, default_wireframe, retile_surround  # noqa: E402
from render.context import create_offscreen  # noqa: E402
from render.offscreen import OffscreenRenderer  # noqa: E402
from render.programs import load_program  # noqa: E402
from render.renderer import GL_FRAMEBUFFER_SRGB, GL_SRGB8_ALPHA8, photo_filter, photo_to_rgba  # noqa: E402

SIZES = ((512, 512), (1280, 720), (1920, 1080))
# iBUG landmarks on the 512 x 512 astronaut (see tests/conftest.py)
LANDMARKS = {36: (195, 101), 39: (212, 104), 42: (238, 105), 45: (255, 104), 27: (225, 103), 33: (224, 134),
             48: (201, 140), 54: (245, 141), 8: (221, 178)}


def face_for(size: tuple[int, int]):
    """(photo BGR of ``size``, wireframe on its face)."""
    import skimage.data

    w, h = size
    src = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    s = h / src.shape[0]
    scaled = cv2.resize(src, (round(src.shape[1] * s), h), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_CUBIC)
    pad = w - scaled.shape[1]
    left = pad // 2
    photo = cv2.copyMakeBorder(scaled, 0, 0, left, pad - left, cv2.BORDER_REFLECT) if pad > 0 else scaled[:, :w]
    wf = default_wireframe()
    idx = sorted(LANDMARKS)
    dst = np.array([LANDMARKS[i] for i in idx], float) * s + [left, 0]
    a = np.c_[wf.nodes[wf.ibug68[idx]], np.ones(len(idx))]
    m, *_ = np.linalg.lstsq(a, dst, rcond=None)
    nodes = np.c_[wf.nodes, np.ones(wf.n_nodes)] @ m
    return np.ascontiguousarray(photo), retile_surround(wf.with_nodes(nodes.astype(np.float32)), w, h,
                                                        reach=SURROUND_REACH)


def pose_sequence(rig: Rig, n: int = 120) -> np.ndarray:
    """(n, N, 2) node positions: talking-like jaw and lip motion, blinks, a little head sway."""
    t = np.arange(n) / 30.0
    c = np.stack([controls(jaw_open=0.5 + 0.5 * np.sin(7 * x), lip_round=0.5 + 0.5 * np.sin(3 * x),
                           lip_close=float(np.sin(5 * x) > 0.8), smile=0.3 + 0.3 * np.sin(x),
                           blink_l=float((k % 60) < 4), blink_r=float((k % 60) < 4),
                           head_dx=0.05 * np.sin(0.7 * x), head_dy=0.03 * np.sin(0.5 * x),
                           head_roll=3 * np.sin(0.3 * x))
                  for k, x in enumerate(t)])
    return rig.pose_many(c)


def _rate(frame, seconds: float) -> float:
    """Frames per second of ``frame()`` over about ``seconds`` (at least 5 frames)."""
    n, t0 = 0, time.perf_counter()
    while True:
        frame()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and n >= 5:
            return n / dt


def bench_size(gl, size, seconds: float, rounds: int = 6) -> dict:
    """Best frames/s of each mode; the modes take turns, so a busy moment hits them alike."""
    photo, wf = face_for(size)
    nodes = pose_sequence(Rig(wf))
    renderers = {m: OffscreenRenderer(photo, wf, msaa=m, context=gl) for m in (0, 4)}
    ceiling, release_ceiling = ceiling_frame(gl, photo)
    k = [0]

    def draw_only(r):
        def f():
            r.draw(nodes[k[0] % len(nodes)])
            r.ctx.finish()
            k[0] += 1
        return f

    def with_readback(r):
        def f():
            r.render(nodes[k[0] % len(nodes)])
            k[0] += 1
        return f

    from render.frames import DamagedFrames, rgba_to_yuv420p

    damaged = {fmt: DamagedFrames(renderers[0], pixel_format=fmt) for fmt in ("rgba", "yuv420p")}

    def through(frames):
        def f():
            frames.render(nodes[k[0] % len(nodes)])
            k[0] += 1
        return f

    def yuv_readback():
        rgba_to_yuv420p(renderers[0].render(nodes[k[0] % len(nodes)]))
        k[0] += 1

    modes = {"render_msaa0": draw_only(renderers[0]), "readback_msaa0": with_readback(renderers[0]),
             "render_msaa4": draw_only(renderers[4]), "readback_msaa4": with_readback(renderers[4]),
             "dirty": through(damaged["rgba"]), "readback_yuv": yuv_readback, "dirty_yuv": through(damaged["yuv420p"]),
             "ceiling": ceiling}
    try:
        best = dict.fromkeys(modes, 0.0)
        for f in modes.values():  # warm up: shader variants, first touch of buffers
            for _ in range(5):
                f()
        for _ in range(rounds):
            for name, f in modes.items():
                gl.make_current()
                best[name] = max(best[name], _rate(f, seconds / rounds))
        d = damaged["rgba"]
        best["dirty_share"] = d.pixels_drawn / max(1, d.frames) / (size[0] * size[1])
        return best
    finally:
        release_ceiling()
        for r in renderers.values():
            r.close()


def ceiling_frame(gl, photo: np.ndarray):
    """A full-frame textured quad: same texture, target, output encoding and readback as the renderer.

    Returns (frame callable, release callable).
    """
    from render.context import bind_default_framebuffer

    ctx = gl.ctx
    gl.make_current()
    h, w = photo.shape[:2]
    rgba = photo_to_rgba(photo)
    tex = ctx.texture((w, h), 4, rgba.tobytes(), internal_format=GL_SRGB8_ALPHA8)
    tex.build_mipmaps()
    tex.filter = photo_filter(1.0)  # the renderer's sampler state at this (1:1) scale
    color = ctx.texture((w, h), 4, internal_format=GL_SRGB8_ALPHA8)
    fbo = ctx.framebuffer([color])
    prog = load_program(ctx, "quad")
    prog["u_photo"].value = 0
    prog["u_encode_srgb"].value = False
    vbo = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], "f4").tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "2f", "in_clip")])
    buf = np.empty((h, w, 4), np.uint8)

    def frame():
        fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.enable_direct(GL_FRAMEBUFFER_SRGB)
        tex.use(0)
        vao.render(ctx.TRIANGLE_STRIP)
        fbo.read_into(buf, components=4, alignment=1)

    def release():
        gl.make_current()
        bind_default_framebuffer(ctx)
        for o in (vao, vbo, prog, fbo, color, tex):
            o.release()

    return frame, release


def bench_window(seconds: float, rounds: int = 4) -> dict:
    """Frames/s of a glfw window (draw + swap + finish), redrawing what changed and whole, in turns."""
    import os
    import shutil
    import subprocess

    xvfb = None
    if not os.environ.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            print("window: no display and no Xvfb; skipped")
            return {}
        os.environ["DISPLAY"] = ":97"
        xvfb = subprocess.Popen(["Xvfb", ":97", "-screen", "0", "1920x1080x24", "-noreset"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)
    from render.window import FaceWindow

    out = {}
    try:
        for size in ((1280, 720), (1920, 1080)):
            photo, wf = face_for(size)
            nodes = pose_sequence(Rig(wf))
            k = [0]
            wins = {name: FaceWindow(photo, wf, size=size, vsync=False, dirty=(name == "dirty"),
                                     frame_source=lambda t, nodes=nodes, k=k: nodes[k[0] % len(nodes)]) for name in ("dirty", "whole")}
            try:
                def frame(win, k=k):
                    def f():
                        win.step()
                        win._gl.ctx.finish()
                        k[0] += 1
                    return f

                best = dict.fromkeys(wins, 0.0)
                for win in wins.values():
                    for _ in range(5):
                        frame(win)()
                for _ in range(rounds):
                    for name, win in wins.items():
                        best[name] = max(best[name], _rate(frame(win), seconds / rounds))
                key = f"{size[0]}x{size[1]}"
                out[key] = {n: round(v, 1) for n, v in best.items()}
                print(f"window {key}: {best['dirty']:.1f} fps redrawing what changed, {best['whole']:.1f} fps whole")
            finally:
                for win in wins.values():
                    win.close()
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait()
            del os.environ["DISPLAY"]
    return out


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (4096 / 2 ** 20)


def memory(gl, frames: int, size=(512, 512)) -> dict:
    photo, wf = face_for(size)
    nodes = pose_sequence(Rig(wf))
    with OffscreenRenderer(photo, wf, context=gl) as r:
        for k in range(500):
            r.render(nodes[k % len(nodes)])
        start = rss_mb()
        samples = []
        t0 = time.perf_counter()
        for k in range(frames):
            r.render(nodes[k % len(nodes)])
            if (k + 1) % (frames // 10) == 0:
                samples.append(round(rss_mb(), 2))
        dt = time.perf_counter() - t0
    return {"size": f"{size[0]}x{size[1]}", "frames": frames, "rss_start_mb": round(start, 2),
            "rss_end_mb": samples[-1], "growth_mb": round(samples[-1] - start, 2), "rss_samples_mb": samples,
            "fps": round(frames / dt, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0,
                    help="timing per measurement, split over 6 interleaved rounds (best round counts)")
    ap.add_argument("--memory", action="store_true", help="also render --frames frames and report RSS growth")
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--backend", default=None, help="egl, osmesa or glfw (default: $FACEMAP_GL or the first)")
    ap.add_argument("--window", action="store_true", help="also time a glfw window at 720p and 1080p")
    args = ap.parse_args()

    gl = create_offscreen(args.backend)
    info = gl.ctx.info
    print(f"GL: {info['GL_RENDERER']} | {info['GL_VERSION']} ({gl.backend})")
    fps, ceiling, detail = {}, {}, {}
    dirty, share = {}, {}
    print(f"{'size':>10} {'render':>8} {'+read':>8} {'msaa4':>8} {'msaa4+rd':>9} {'ceiling':>8} {'ratio':>6}"
          f" {'dirty':>8} {'ratio':>6} {'share':>6} {'full-yuv':>9} {'dirty-yuv':>9}")
    for size in SIZES:
        key = f"{size[0]}x{size[1]}"
        r = bench_size(gl, size, args.seconds)
        fps[key] = round(r["readback_msaa0"], 1)
        ceiling[key] = round(r["ceiling"], 1)
        dirty[key] = round(r["dirty"], 1)
        share[key] = round(r["dirty_share"], 3)
        detail[key] = {k: round(v, 3 if k == "dirty_share" else 1) for k, v in r.items()}
        print(f"{key:>10} {r['render_msaa0']:8.1f} {r['readback_msaa0']:8.1f} {r['render_msaa4']:8.1f} "
              f"{r['readback_msaa4']:9.1f} {r['ceiling']:8.1f} {r['readback_msaa0'] / r['ceiling']:6.0%}"
              f" {r['dirty']:8.1f} {r['dirty'] / r['ceiling']:6.0%} {r['dirty_share']:6.0%}"
              f" {r['readback_yuv']:9.1f} {r['dirty_yuv']:9.1f}")
    if args.memory:
        m = memory(gl, args.frames)
        detail["memory"] = m
        print(f"memory: {m['frames']} frames at {m['size']}: RSS {m['rss_start_mb']} -> {m['rss_end_mb']} MB "
              f"(growth {m['growth_mb']:+.2f} MB), samples {m['rss_samples_mb']}")
    line = {"fps": fps, "ceiling_fps": ceiling, "dirty_fps": dirty, "dirty_share": share}
    if args.window:
        line["window_fps"] = detail["window"] = bench_window(args.seconds)
    print("detail: " + json.dumps(detail))
    gl.release()
    print(json.dumps(line))


if __name__ == "__main__":
    main()
