"""Where a video frame's time goes, and what the encoder's preset and MSAA would change.

1. **Render stage split** at 512x512 and 1280x720 on a real speech track of the
   bundled face (``--photo PATH`` another, e.g. the corpus's close-up ``audrey.jpg``): per frame, the dirty rectangle (``Damage.rect``), the draw
   calls, the readback, the I420 conversion and the paste, in ms, with
   llvmpipe rasterising in the calling thread (``LP_NUM_THREADS=0``, what
   ``render_video`` sets) and with its own threads (the driver's default).
   Each runs in a fresh process, since llvmpipe reads the setting once.
   ``cpu_total`` is the process's CPU ms a frame (all threads), which a loaded
   machine does not inflate as it does the wall times.  Then, in the calling
   thread, the **layers** of whole frames: each draw call of the same frames
   (mouth interior, eyes, skin with the surround: the face layer, edge strips)
   timed alone, the GL finished before and after it, so a layer's per-pixel
   cost shows without the dirty rectangle.
2. **x264 settings** (CRF 20, one thread: ultrafast, superfast, veryfast, and
   veryfast with a cheaper motion search ``me=dia`` and/or sub-pixel
   refinement ``subme=1``) on the same frames at the photo's size fed as I420:
   ffmpeg's CPU ms a frame, the file's size and its PSNR against the frames.
3. **MSAA**: a jaw-open frame at 0 and 4 samples, mean and largest
   difference (/255) and the first frame's time of each.

Ends with one JSON line.  Run: ``python bench/export_split.py [--photo PATH] [--render-only]``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]  # keep `import render` the package
sys.path.insert(0, str(ROOT))

PHOTO = Path(os.environ.get("FACEMAP_BENCH_PHOTO") or ROOT / "assets" / "faces" / "astronaut.jpg")
#: x264 settings compared: name -> ffmpeg arguments (CRF 20 and one thread added to each).
X264 = {"ultrafast": ["-preset", "ultrafast"], "superfast": ["-preset", "superfast"],
        "veryfast": ["-preset", "veryfast"],
        "veryfast me=dia": ["-preset", "veryfast", "-x264-params", "me=dia"],
        "veryfast subme=1": ["-preset", "veryfast", "-x264-params", "subme=1"],
        "veryfast me=dia:subme=1": ["-preset", "veryfast", "-x264-params", "me=dia:subme=1"]}
TEXT = ("Hello, and welcome to the museum of computing. Today we will look at the first machines, "
        "the people who built them, and the programs that made them useful.")


def _poses():
    import numpy as np

    from facemap.face import load_photo_and_fit
    from facemap.rig.cache import cached_rig
    from facemap.speech import synthesize
    from facemap.speech.rest import rested_clip

    photo, fit = load_photo_and_fit(PHOTO, quiet=True)
    s = synthesize(TEXT)
    clip = rested_clip(s.timeline, s.audio, s.sample_rate, s.duration, fps=30.0, motion="subtle")
    r = clip.rested
    t = np.round(np.arange(r.n_frames) * (1000.0 / 30.0))
    c = np.stack([r.track.sample(x) for x in t]).astype(np.float32)
    return photo, fit, cached_rig(fit.wireframe).pose_many(c)


def split(size) -> dict:
    """Per-frame ms of each step of a dirty-rectangle frame (run in its own process)."""
    from render.frames import DamagedFrames, rgba_to_yuv420p
    from render.offscreen import OffscreenRenderer

    photo, fit, nodes = _poses()
    steps = dict.fromkeys(("rect", "draw", "read", "convert", "paste"), 0.0)
    with OffscreenRenderer(photo, fit.wireframe, size=size) as o:
        frames = DamagedFrames(o, pixel_format="yuv420p")
        for n in nodes[:10]:
            frames.render(n)  # warm up
        drawn = 0
        c0 = time.process_time()
        for n in nodes:
            t0 = time.perf_counter()
            rect = frames.damage.rect(n)
            t1 = time.perf_counter()
            if rect is None:
                steps["rect"] += t1 - t0
                continue
            o.draw(n, rect=rect)
            t2 = time.perf_counter()
            region = o.read(rect=rect)
            t3 = time.perf_counter()
            yuv = rgba_to_yuv420p(region)
            t4 = time.perf_counter()
            frames._paste(frames._bufs[0], yuv, rect)
            t5 = time.perf_counter()
            for k, a, b in (("rect", t0, t1), ("draw", t1, t2), ("read", t2, t3), ("convert", t3, t4),
                            ("paste", t4, t5)):
                steps[k] += b - a
            drawn += 1
        cpu = time.process_time() - c0
    out = {k: round(v * 1e3 / len(nodes), 3) for k, v in steps.items()}
    out["total"] = round(sum(out.values()), 3)
    out["cpu_total"] = round(cpu * 1e3 / len(nodes), 3)
    out["dirty_share"] = round(frames.pixels_drawn / max(1, frames.frames) / (size[0] * size[1]), 3)
    out["frames"] = len(nodes)
    return out


def layers(size) -> dict:
    """Per-frame GL ms of each layer's draw call on whole frames (run in its own process)."""
    import moderngl

    from render.offscreen import OffscreenRenderer

    photo, fit, nodes = _poses()
    names = ("mouth", "eyes", "photo", "fringe")
    ms = dict.fromkeys(names, 0.0)
    with OffscreenRenderer(photo, fit.wireframe, size=size) as o:
        r, ctx = o.renderer, o.ctx
        vaos = r._layers(True).vaos  # the draw calls of an sRGB target (the renderer's internals)
        o.draw(nodes[0])
        step = max(1, len(nodes) // 60)  # 60 frames across the sentence are enough for a per-pixel cost
        picked = nodes[::step]
        for n in picked:
            o.draw(n)  # state (uniforms, strips, textures) of this frame; then each layer again alone
            for name in names:
                ctx.finish()
                t0 = time.perf_counter()
                if name == "fringe":
                    ctx.enable(moderngl.BLEND)  # as draw has it for the strips
                vaos[name].render(moderngl.TRIANGLES, vertices=r._counts[name])  # same state as in draw
                ctx.disable(moderngl.BLEND)
                ctx.finish()
                ms[name] += time.perf_counter() - t0
        t0 = time.perf_counter()
        for n in picked:
            o.draw(n)
        ctx.finish()
        whole = time.perf_counter() - t0
    out = {("face" if k == "photo" else k): round(v * 1e3 / len(picked), 3) for k, v in ms.items()}
    out["whole_draw"] = round(whole * 1e3 / len(picked), 3)
    return out


def presets() -> dict:
    import numpy as np

    from facemap.video.export import ffmpeg_exe
    from render.frames import rgba_to_yuv420p
    from render.offscreen import OffscreenRenderer

    photo, fit, nodes = _poses()
    with OffscreenRenderer(photo, fit.wireframe) as o:
        w, h = o.size
        yuv = [rgba_to_yuv420p(o.render(n)) for n in nodes]
    raw = np.stack(yuv).astype(np.float64)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "p.mp4"
        for preset, args in X264.items():
            cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "yuv420p",
                   "-s", f"{w}x{h}", "-r", "30", "-i", "pipe:0", "-c:v", "libx264", *args, "-crf", "20",
                   "-pix_fmt", "yuv420p", "-threads", "1", str(path)]
            p = subprocess.Popen(cmd, stdin=subprocess.PIPE)
            for f in yuv:
                p.stdin.write(f.data)
            p.stdin.close()
            _, _, use = os.wait4(p.pid, 0)
            dec = subprocess.run([ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "yuv420p",
                                  "-"], capture_output=True, check=True).stdout
            mse = ((np.frombuffer(dec, np.uint8).reshape(raw.shape) - raw) ** 2).mean()
            out[preset] = {"cpu_ms_per_frame": round((use.ru_utime + use.ru_stime) * 1e3 / len(yuv), 2),
                           "kbytes": path.stat().st_size // 1024, "psnr_db": round(10 * np.log10(255 ** 2 / mse), 2)}
    return out


def msaa() -> dict:
    import numpy as np

    from facemap.face import load_photo_and_fit
    from facemap.rig import POSES
    from facemap.rig.cache import cached_rig
    from render.offscreen import OffscreenRenderer

    photo, fit = load_photo_and_fit(PHOTO, quiet=True)
    nodes = cached_rig(fit.wireframe).pose(POSES["jaw-open"])
    frames, first = {}, {}
    for samples in (0, 4):
        with OffscreenRenderer(photo, fit.wireframe, msaa=samples) as r:
            t0 = time.perf_counter()
            frames[samples] = r.render(nodes)[..., :3].astype(int)
            first[samples] = round((time.perf_counter() - t0) * 1e3, 1)
    d = np.abs(frames[0] - frames[4]).max(axis=2)
    return {"mean_diff": round(float(d.mean()), 4), "max_diff": int(d.max()), "pixels_over_16": int((d > 16).sum()),
            "first_frame_ms": first}


def _child(what: str, lp: str | None) -> dict:
    env = dict(os.environ)
    env.pop("LP_NUM_THREADS", None)
    if lp is not None:
        env["LP_NUM_THREADS"] = lp
    r = subprocess.run([sys.executable, __file__, "--child", what], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{what} failed: {r.stderr[-800:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photo", type=Path, help="another face than the bundled astronaut")
    ap.add_argument("--render-only", action="store_true", help="the render split and layers only (no x264, no MSAA)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.photo is not None:  # children get it through the environment
        if not args.photo.is_file():
            raise SystemExit(f"{args.photo}: no such photo")
        os.environ["FACEMAP_BENCH_PHOTO"] = str(args.photo.resolve())
    if args.child:
        what = args.child
        if what.startswith("split:"):
            print(json.dumps(split(tuple(int(v) for v in what[6:].split("x")))))
        elif what.startswith("layers:"):
            print(json.dumps(layers(tuple(int(v) for v in what[7:].split("x")))))
        elif what == "presets":
            print(json.dumps(presets()))
        else:
            print(json.dumps(msaa()))
        return
    out: dict = {"photo": Path(os.environ.get("FACEMAP_BENCH_PHOTO") or PHOTO).name, "split_ms_per_frame": {}}
    for size in ("512x512", "1280x720"):
        for label, lp in (("calling_thread", "0"), ("llvmpipe_threads", None)):
            r = _child(f"split:{size}", lp)
            out["split_ms_per_frame"][f"{size} {label}"] = r
            print(f"{size:>9} {label:>17}: " + ", ".join(f"{k} {v}" for k, v in r.items()))
        r = out.setdefault("layers_ms_per_frame", {})[size] = _child(f"layers:{size}", "0")
        print(f"{size:>9} {'layers, whole':>17}: " + ", ".join(f"{k} {v}" for k, v in r.items()))
    if not args.render_only:
        out["x264"] = _child("presets", "0")
        for k, v in out["x264"].items():
            print(f"x264 {k:>23}: {v['cpu_ms_per_frame']} CPU ms/frame, {v['kbytes']} KB, PSNR {v['psnr_db']} dB")
        out["msaa"] = _child("msaa", "0")
        print(f"MSAA 4 vs 0, jaw-open: {out['msaa']}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
