"""The floor of ``facemap speak``: each stage alone, and the real-time multiple it allows.

    python bench/speak_floor.py [--photo PATH ...] [--runs 3]

For each face (default: the bundled astronaut, a small face in its photo,
and the corpus's audrey, a close-up whose face fills the frame) at 512x512
and 1280x720, a fresh process goes through what ``facemap speak`` does, one
stage at a time, and times each alone (wall seconds and CPU seconds):

(c) start-up: the interpreter and imports, the TTS (espeak-ng) with the
    timeline (the rested control track), loading the stored fit and rig
    and posing every frame, and bringing up the renderer (GL context,
    shaders, textures, the rest frame);
(b) render alone: every frame drawn and read back in its dirty rectangle and
    converted to I420, as ``render_video`` makes them, with no encoder
    running (each frame is then copied into memory, outside the timing);
(a) encode alone: those frames, already in memory, piped into the very
    encoder ``render_video`` starts (x264 ``veryfast`` crf 20 + AAC, through
    ``facemap.video.export.write_mp4``), with 1 and with 2 x264 threads;
(d) the whole: ``facemap speak`` itself in fresh processes (median of ``--runs``,
    after one warm-up that stores the fit and rig).

Times print as wall/CPU seconds, each the least of ``--runs`` runs (the
machine's other load only adds to them); the whole also as the median.  Each stage's real-time multiple is the
speech's length (the sentence's TTS audio, 8.8 s, as ``bench/speak.py``
counts it) over that stage's CPU seconds (what it takes alone on an idle
core; the wall times also carry whatever else the machine runs; for two x264
threads, half its CPU seconds): what the command could reach if nothing else
took any time.  Two bounds follow for two cores, on CPU seconds: start-up (one
thread) + the slower of render and encode (each on its own core, overlapped:
the present design), and start-up + (render + encode) / 2 (both cores busy
all the time: the most any split of the work could give).  x264
``ultrafast`` is timed too, as the encoder's own floor (its file is larger).
Ends with one JSON line.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = ("Hello, and welcome to the museum of computing. Today we will look at the first machines, "
        "the people who built them, and the programs that made them useful.")
PHOTOS = [ROOT / "assets" / "faces" / "astronaut.jpg", Path.home() / ".cache" / "facemap" / "corpus" / "audrey.jpg"]
SIZES = ((512, 512), (1280, 720))


def _cpu() -> float:
    """CPU seconds of this process (all its threads: llvmpipe's too)."""
    return time.process_time()


def child(photo: str, size: tuple[int, int], launched: float, out_dir: str) -> dict:
    """Run the stages of ``facemap speak PHOTO TEXT --size WxH`` one at a time; seconds per stage."""
    import resource

    stages: dict[str, dict] = {}
    t_imp = time.time()
    import numpy as np

    from facemap.face import load_photo_and_fit
    from facemap.mapping.iris import irises_for
    from facemap.rig.cache import cached_rig
    from facemap.speech.expression import speak
    from facemap.speech.motion import accents
    from facemap.speech.rest import RestEnds, rested_clip
    from facemap.video.export import frame_count, write_mp4
    from facemap.video.frames import ENCODER_QUEUE
    from render.context import rasterise_in_calling_thread
    from render.frames import DamagedFrames
    from render.offscreen import OffscreenRenderer

    now = time.time()
    # the interpreter's start is before this script's first line: CPU from the process's own clock
    stages["imports"] = {"wall": now - launched, "cpu": _cpu(), "from_script_start": now - t_imp}

    def stage(name: str, fn):
        w0, c0 = time.perf_counter(), _cpu()
        r = fn()
        stages[name] = {"wall": time.perf_counter() - w0, "cpu": _cpu() - c0}
        return r

    said = stage("tts", lambda: speak(TEXT))
    speech = said.speech
    face = stage("fit_load", lambda: load_photo_and_fit(photo))
    clip = stage("timeline", lambda: rested_clip(
        speech.timeline, speech.audio, speech.sample_rate, speech.duration, fps=30.0, rest=RestEnds(None, None),
        motion="subtle", expressions=said.expressions, accent=accents(speech.timeline, stress=said.synthesis.stress)))
    n = frame_count(clip.rested.duration_ms, 30.0)

    def pose():
        t_ms = np.round(np.arange(n) * (1000.0 / 30.0))
        controls = np.stack([clip.rested.track.sample(t) for t in t_ms]).astype(np.float32)
        return cached_rig(face[1].wireframe).pose_many(controls)

    nodes = stage("rig_pose", pose)
    rasterise_in_calling_thread()

    def gl():
        r = OffscreenRenderer(face[0], face[1].wireframe, size=size, irises=irises_for(face[0], face[1].wireframe))
        return r, DamagedFrames(r, pixel_format="yuv420p", buffers=ENCODER_QUEUE + 2)

    r, source = stage("gl_setup", gl)
    frames = []
    w_render = c_render = 0.0
    for i in range(n):
        w0, c0 = time.perf_counter(), _cpu()
        f = source.render(nodes[i])
        w_render += time.perf_counter() - w0
        c_render += _cpu() - c0
        frames.append(f.copy())
    stages["render"] = {"wall": w_render, "cpu": c_render, "dirty_share": source.pixels_drawn / (n * size[0] * size[1])}
    r.close()
    for name, threads, preset in (("encode_t1", 1, "veryfast"), ("encode_t2", 2, "veryfast"),
                                  ("encode_ultrafast_t1", 1, "ultrafast")):
        st: dict = {}
        out = Path(out_dir) / f"floor-{name}.mp4"
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        w0, p0 = time.perf_counter(), _cpu()
        write_mp4(out, frames, fps=30.0, size=size, n_frames=n, audio=clip.audio, sample_rate=speech.sample_rate,
                  queue=ENCODER_QUEUE, threads=threads, preset=preset, stats=st)
        wall = time.perf_counter() - w0
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        stages[name] = {"wall": wall, "cpu": st["encoder_cpu_s"] + _cpu() - p0,
                                        "x264_cpu": c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime,
                                        "bytes": out.stat().st_size}
    return {"frames": n, "speech_s": speech.duration / 1000.0, "video_s": clip.rested.duration_ms / 1000.0,
            "stages": stages}


def _speak_cmd(photo: Path, size, out: Path) -> list[str]:
    extra = [] if tuple(size) == (512, 512) else ["--size", f"{size[0]}x{size[1]}"]
    return [sys.executable, "-m", "facemap", "speak", str(photo), TEXT, "-o", str(out), *extra]


def measure(photo: Path, size, runs: int, env: dict, d: Path) -> dict:
    subprocess.run(_speak_cmd(photo, size, d / "warm.mp4"), cwd=ROOT, env=env, check=True, capture_output=True)
    whole, kids = [], []
    for _ in range(runs):  # the whole and the stages alternately, so both see the same load
        t0 = time.perf_counter()
        subprocess.run(_speak_cmd(photo, size, d / "o.mp4"), cwd=ROOT, env=env, check=True, capture_output=True)
        whole.append(time.perf_counter() - t0)
        r = subprocess.run([sys.executable, __file__, "--child", str(photo), f"{size[0]}x{size[1]}", repr(time.time()),
                            str(d)], cwd=ROOT, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"stages of {photo.name} {size} failed: {r.stderr.strip()[-800:]}")
        kids.append(json.loads(r.stdout.strip().splitlines()[-1]))
    base = kids[0]
    # a floor: the least each figure came to over the runs (another program's load only adds to it)
    st = {k: {m: min(k_["stages"][k][m] for k_ in kids) for m in base["stages"][k]}
          for k in base["stages"]}
    speech = base["speech_s"]
    startup = ["imports", "tts", "fit_load", "timeline", "rig_pose", "gl_setup"]
    su_wall = sum(st[k]["wall"] for k in startup)
    su_cpu = sum(st[k]["cpu"] for k in startup)
    whole_s = statistics.median(whole)
    best_s = min(whole)
    out = {"photo": photo.name, "size": f"{size[0]}x{size[1]}", "frames": base["frames"], "speech_s": round(speech, 2),
           "whole_s": round(whole_s, 3), "whole_x": round(speech / whole_s, 2),
           "whole_best_s": round(best_s, 3), "whole_best_x": round(speech / best_s, 2),
           "stages": {k: {m: round(v, 4) for m, v in s.items()} for k, s in st.items()},
           "startup_s": round(su_wall, 3)}
    # a stage alone on an idle core takes its CPU time (the wall times above also carry the other
    # programs' load); two x264 threads at best halve its CPU time
    x = {"startup": speech / su_cpu, "render": speech / st["render"]["cpu"],
         "encode_t1": speech / st["encode_t1"]["cpu"], "encode_t2": speech / (st["encode_t2"]["cpu"] / 2),
         "encode_ultrafast_t1": speech / st["encode_ultrafast_t1"]["cpu"]}
    out["x_alone"] = {k: round(v, 2) for k, v in x.items()}
    out["startup_cpu_s"] = round(su_cpu, 3)
    render, enc = st["render"]["cpu"], st["encode_t1"]["cpu"]
    out["bound_x"] = {"pipelined": round(speech / (su_cpu + max(render, enc)), 2),
                      "cpu": round(speech / (su_cpu + (render + enc) / 2), 2)}
    return out


def main() -> None:
    import argparse

    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.path.insert(0, str(ROOT))
        w, h = (int(v) for v in sys.argv[3].split("x"))
        print(json.dumps(child(sys.argv[2], (w, h), float(sys.argv[4]), sys.argv[5])))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--photo", type=Path, action="append", help="face(s) to time (default: astronaut and audrey)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--size", action="append", help="WxH (default 512x512 and 1280x720)")
    args = ap.parse_args()
    photos = args.photo or PHOTOS
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.size] if args.size else SIZES
    for p in photos:
        if not p.is_file():
            raise SystemExit(f"{p}: no such photo")
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as an install runs: from compiled bytecode
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    rows = []
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as d:
        env["FACEMAP_CACHE"] = str(Path(d) / "cache")
        for p in photos:
            for size in sizes:
                row = measure(p.resolve(), size, args.runs, env, Path(d))
                rows.append(row)
                s = row["stages"]
                print(f"{row['photo']} {row['size']} ({row['frames']} frames, speech {row['speech_s']} s): "
                      f"whole {row['whole_s']} s = {row['whole_x']}x (median; fastest {row['whole_best_s']} s = "
                      f"{row['whole_best_x']}x)", flush=True)
                print("   start-up " + ", ".join(f"{k} {s[k]['wall'] * 1e3:.0f}/{s[k]['cpu'] * 1e3:.0f}" for k in
                                                 ("imports", "tts", "fit_load", "timeline", "rig_pose", "gl_setup"))
                      + f" ms wall/CPU = {row['startup_s']}/{row['startup_cpu_s']} s -> {row['x_alone']['startup']}x alone")
                print(f"   render {s['render']['wall']:.3f}/{s['render']['cpu']:.3f} s "
                      f"({s['render']['cpu'] * 1e3 / row['frames']:.2f} CPU-ms/frame, {s['render']['dirty_share']:.2f} of the "
                      f"frame) -> {row['x_alone']['render']}x alone")
                for k in ("encode_t1", "encode_t2", "encode_ultrafast_t1"):
                    e = s[k]
                    print(f"   {k}: {e['wall']:.3f}/{e['cpu']:.3f} s, x264 {e['x264_cpu'] * 1e3 / row['frames']:.2f} "
                          f"CPU-ms/frame, {int(e['bytes'])} bytes -> {row['x_alone'][k]}x alone")
                print(f"   bounds on 2 cores: start-up + the slower of render and encode {row['bound_x']['pipelined']}x;"
                      f" start-up + (render + encode) / 2 {row['bound_x']['cpu']}x", flush=True)
    print(json.dumps({"floor": rows, "loadavg_before": [round(v, 2) for v in load],
                      "loadavg_after": [round(v, 2) for v in os.getloadavg()], "runs": args.runs}))


if __name__ == "__main__":
    main()
