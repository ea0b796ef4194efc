"""Kiosk benchmark: frame time in a window, latency of speech, memory over 200 utterances.

1. **Frame time** (events + tick + draw + swap) of the kiosk window at
   1280x720 (Xvfb, Mesa llvmpipe on a machine without a GPU) while it idles
   and speaks; p50 and p99.
2. **Latency** from ``POST /say`` (client side, before the request is sent)
   to the first sample of the utterance reaching the sound device's DAC
   (PortAudio's ``outputBufferDacTime``) and to the first shown frame whose
   mouth has moved (after its buffer swap), for short sentences, one at a time.
3. **Memory**: resident set size after 10 warm-up utterances and after 200
   more (short ones), headless: the session on a manual clock (faster than
   real time; every frame posed and drawn offscreen at 320x240), real TTS.

Without a display the benchmark starts its own ``Xvfb``; unless
``--system-audio`` is given it starts a private PulseAudio server with a null
sink (which plays in real time) and sends the sound there, so the audio path
is the real one (PortAudio -> ALSA pulse plugin -> PulseAudio).

Targets: p99 frame time < 33 ms, latency < 150 ms, memory growth < 5 %.

Run: ``python bench/kiosk.py [--utterances 200] [--latency-runs 15] [--seconds 8]``.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SENTENCES = ["Hello there.", "How are you?", "Nice to meet you.", "Welcome in.", "Good morning.",
             "The bus is late.", "Please wait here.", "Thank you.", "See you soon.", "Have a good day."]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def start_xvfb() -> subprocess.Popen | None:
    if os.environ.get("DISPLAY"):
        return None
    exe = shutil.which("Xvfb")
    if exe is None:
        sys.exit("bench: no DISPLAY and no Xvfb (apt install xvfb)")
    for n in range(90, 200):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            break
    p = subprocess.Popen([exe, f":{n}", "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10
    while not Path(f"/tmp/.X11-unix/X{n}").exists():
        if p.poll() is not None or time.monotonic() > deadline:
            sys.exit(f"bench: Xvfb :{n} did not start")
        time.sleep(0.05)
    os.environ["DISPLAY"] = f":{n}"
    return p


def start_pulse() -> tuple[subprocess.Popen, str] | None:
    exe = shutil.which("pulseaudio")
    if exe is None:
        print("bench: pulseaudio not installed; using whatever sound device there is", file=sys.stderr)
        return None
    d = tempfile.mkdtemp(prefix="facemap-bench-pulse-")
    run = Path(d) / "run"
    run.mkdir()
    sock = run / "native"
    # The server gets its own HOME and runtime dir; this process only needs to know
    # where it listens -- set before sounddevice is imported: PortAudio lists devices once.
    os.environ["PULSE_SERVER"] = f"unix:{sock}"
    env = dict(os.environ, HOME=d, XDG_RUNTIME_DIR=str(run))
    p = subprocess.Popen([exe, "--daemonize=no", "--exit-idle-time=-1", "-n", "--use-pid-file=no",
                          "--disable-shm=yes", "--load=module-null-sink sink_name=bench rate=44100",
                          f"--load=module-native-protocol-unix socket={sock} auth-anonymous=1"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.monotonic() + 10
    while not sock.exists():
        if p.poll() is not None or time.monotonic() > deadline:
            print("bench: pulseaudio did not start", file=sys.stderr)
            return None
        time.sleep(0.05)
    # A null sink with no stream falls back to 2 s processing blocks, so a stream that
    # (re)connects -- new, or recovering from an underrun -- waits up to 2 s; a real sink
    # does not.  Keeping a low-latency stream of silence connected makes it behave like one.
    keeper = None
    if shutil.which("pacat"):
        with open("/dev/zero", "rb") as zeros:
            keeper = subprocess.Popen(["pacat", "-p", "--latency-msec=20", "--raw", "--format=s16le",
                                       "--rate=22050", "--channels=1"], stdin=zeros,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return p, d, keeper


def load_face():
    from facemap.cli.live import load_face as _load
    from facemap.face import Face
    from facemap.rig import Rig

    photo, fit = _load(str(ROOT / "assets" / "faces" / "astronaut.jpg"), None)
    return Face(photo, fit, Rig(fit.wireframe))


def post(conn: http.client.HTTPConnection, path: str, body: dict | None = None) -> dict:
    conn.request("POST" if body is not None else "GET", path, body=None if body is None else json.dumps(body),
                 headers={"Content-Type": "application/json"})
    r = conn.getresponse()
    return json.loads(r.read())


def bench_window(face, *, seconds: float, latency_runs: int, size=(1280, 720)) -> dict:
    """Frame times and latencies with the kiosk in a window, sound through the device."""
    import glfw  # noqa: F401 - fail early without glfw

    from facemap.live.audio_out import AudioOutput, open_output
    from facemap.live.kiosk import KioskSession, run_window
    from facemap.live.kiosk_http import make_server

    out = open_output()
    if isinstance(out, AudioOutput):
        out.wait_running(5.0)
    s = KioskSession(face, out)
    srv = make_server(s, "127.0.0.1", 0).start()
    stop = threading.Event()
    frame_times: list[float] = []
    shown_move: dict[str, float] = {}
    ready = threading.Event()

    def on_frame(win, press, n):
        if n == 1 and isinstance(out, AudioOutput):
            # Opening the window holds the GIL long enough to underrun the device once;
            # let it settle before anything is said (the CLI does the same).
            out.wait_running(5.0)
        if n == 1:
            ready.set()
        cur = s._current
        if cur is not None and cur.t_first_move is not None and cur.id not in shown_move:
            shown_move[cur.id] = time.monotonic()  # after the swap of the first moved frame

    lat = {"first_sample": [], "first_move": [], "ready": []}

    def client():
        host, port = srv.server_address[:2]
        c = http.client.HTTPConnection(host, port, timeout=10)
        ready.wait(30)
        time.sleep(1.0)  # idle frames first
        t_end = time.monotonic() + seconds
        k = 0
        while (k < latency_runs or time.monotonic() < t_end) and not stop.is_set():
            text = SENTENCES[k % len(SENTENCES)]
            t0 = time.monotonic()
            uid = post(c, "/say", {"text": text})["id"]
            while post(c, f"/status/{uid}")["state"] not in ("done", "failed", "stopped"):
                time.sleep(0.01)
            it = s._history[uid]
            if it.audio_kind == "audio" and it.first_sample_time is not None:
                lat["first_sample"].append(it.first_sample_time - t0)
            if uid in shown_move:
                lat["first_move"].append(shown_move[uid] - t0)
            lat["ready"].append(it.t_ready - t0)
            k += 1
            time.sleep(0.2)
        c.close()
        stop.set()

    th = threading.Thread(target=client, daemon=True)
    th.start()
    try:
        run_window(s, stop=stop, size=size, fps=60, frame_times=frame_times, on_frame=on_frame)
    finally:
        stop.set()
        th.join(10)
        srv.close()
        s.close()
        kind, desc = out.kind, out.describe()
        underflows = getattr(out, "underflows", None)
        out.close()
    ft = np.array(frame_times[30:]) * 1000  # skip the first frames (shader compile, warm-up)
    res = {"size": f"{size[0]}x{size[1]}", "frames": int(ft.size), "frame_p50_ms": float(np.percentile(ft, 50)),
           "frame_p99_ms": float(np.percentile(ft, 99)), "frame_max_ms": float(ft.max()), "audio": kind,
           "audio_device": desc, "underflows": underflows, "latency_runs": len(lat["ready"])}
    for k, v in lat.items():
        if v:
            a = np.array(v) * 1000
            res[f"latency_{k}_p50_ms"] = float(np.percentile(a, 50))
            res[f"latency_{k}_max_ms"] = float(a.max())
    return res


def bench_memory(face, *, utterances: int, warmup: int = 10, size=(320, 240)) -> dict:
    """RSS before/after ``utterances`` short utterances, headless on a manual clock."""
    from render.offscreen import OffscreenRenderer

    from facemap.live.clocks import ManualClock, WallOutput
    from facemap.live.kiosk import KioskConfig, KioskSession

    clock = ManualClock()
    s = KioskSession(face, WallOutput(time_source=clock), time_source=clock, config=KioskConfig(history=64))
    r = OffscreenRenderer(face.photo, face.fit.wireframe, size=size)
    frames = 0

    def say_all(n: int, offset: int) -> None:
        nonlocal frames
        for k in range(n):
            s.say(SENTENCES[(k + offset) % len(SENTENCES)] + f" Number {k + offset}.")
            while True:
                fs = s.tick()
                r.render(fs.nodes)
                frames += 1
                if s.idle():
                    break
                st = s._current
                if st is None:
                    time.sleep(0.001)  # TTS on the worker (real time)
                    continue
                clock.advance(1 / 30)

    t0 = time.perf_counter()
    say_all(warmup, 0)
    import gc

    gc.collect()
    before = rss_mb()
    say_all(utterances, warmup)
    gc.collect()
    after = rss_mb()
    wall = time.perf_counter() - t0
    r.close()
    s.close()
    return {"utterances": utterances, "rss_before_mb": before, "rss_after_mb": after,
            "rss_growth_pct": 100 * (after - before) / before, "frames": frames,
            "session_s": round(s.now(), 1), "wall_s": round(wall, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--utterances", type=int, default=200)
    ap.add_argument("--latency-runs", type=int, default=15)
    ap.add_argument("--seconds", type=float, default=8.0, help="least time speaking in the window")
    ap.add_argument("--system-audio", action="store_true", help="use the system's sound device, not a null sink")
    args = ap.parse_args()

    import signal

    # Killed (timeout, Ctrl-C): still stop the X and sound servers this started.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    procs = []
    x = start_xvfb()
    if x is not None:
        procs.append(x)
    pulse = None if args.system_audio else start_pulse()
    if pulse is not None:
        procs += [q for q in (pulse[2], pulse[0]) if q is not None]
    try:
        face = load_face()
        win = bench_window(face, seconds=args.seconds, latency_runs=args.latency_runs)
        mem = bench_memory(face, utterances=args.utterances)
    finally:
        for p in procs:
            p.terminate()
            p.wait(5)
        if pulse is not None:
            shutil.rmtree(pulse[1], ignore_errors=True)

    rows = [
        ("frame time p50 (window %s)" % win["size"], f"{win['frame_p50_ms']:.1f} ms", ""),
        ("frame time p99", f"{win['frame_p99_ms']:.1f} ms", "< 33 ms"),
        ("POST /say -> first audio sample (p50 / max)",
         f"{win.get('latency_first_sample_p50_ms', float('nan')):.0f} / "
         f"{win.get('latency_first_sample_max_ms', float('nan')):.0f} ms", "< 150 ms"),
        ("POST /say -> first mouth movement shown (p50 / max)",
         f"{win.get('latency_first_move_p50_ms', float('nan')):.0f} / "
         f"{win.get('latency_first_move_max_ms', float('nan')):.0f} ms", "< 150 ms"),
        ("POST /say -> synthesised (p50)", f"{win.get('latency_ready_p50_ms', float('nan')):.0f} ms", ""),
        (f"RSS after 10 / after {mem['utterances']} more utterances",
         f"{mem['rss_before_mb']:.1f} / {mem['rss_after_mb']:.1f} MB", ""),
        ("RSS growth", f"{mem['rss_growth_pct']:+.2f} %", "< 5 %"),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"sound: {win['audio']} ({win['audio_device']}), {win['latency_runs']} latency runs, "
          f"{win['frames']} frames timed, {mem['frames']} headless frames")
    for name, val, target in rows:
        print(f"  {name:<{w}}  {val:>18}  {target}")
    print(json.dumps({"window": win, "memory": mem}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
