"""Real-time commands: ``facemap play``, ``facemap kiosk``, ``facemap edit``.

``facemap play PHOTO (TEXT | --audio WAV [--text T] | --timeline FILE [--audio WAV]) [--fit fit.json] [--size WxH]``
    One utterance in a window with sound; R replay, Space pause, W wireframe, Q/Esc quit.
``facemap kiosk [PHOTO] [--port 8765] [--host 127.0.0.1] [--allow-remote] [--headless] [--record out.mp4] [--camera N|PATH] [--mirror]``
    A long-running talking head: says each line of standard input and each
    ``POST /say`` (see ``facemap.live.kiosk_http``), in order; inline tags
    (``[smile] Welcome!``) set expressions; with ``--camera`` it looks at the visitor,
    with ``--mirror`` it mirrors them while it has nothing to say.
``facemap edit PHOTO [--fit fit.json] -o fixed.json``
    Drag wireframe nodes to correct a fit; S saves, U undoes.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

from .args import (SIZE_HELP, VIDEO_SIZE_HELP, add_fit_options, number, parse_size, parse_video_size, read_text_arg,
                   seed, video_path, words_per_minute)
from ..errors import FacemapError

__all__ = ["add_commands", "load_face"]



def _sound_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-sound", action="store_true", help="do not open a sound device (silent, wall clock)")
    p.add_argument("--device", help="sound output device (number or part of its name; default: the system's)")
    p.add_argument("--latency", type=number(0, 2, unit="seconds"), default=0.03,
                   help="sound output latency asked for, 0-2 seconds (default 0.03)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="play the face saying something in a window, with sound",
                       description="Play one utterance in a window; the mouth follows the audio clock. "
                                   "Keys: R replay, Space pause, W wireframe, Q/Esc quit.")
    p.add_argument("photo", help="photo of a frontal face")
    p.add_argument("text", nargs="?", help="what to say (text to speech); @FILE reads it from a file")
    p.add_argument("--audio", help="a recording to lip-sync (or the sound of --timeline)")
    p.add_argument("--text", dest="transcript", help="what --audio says (aligns instead of recognising)")
    p.add_argument("--timeline", help="timeline file: Rhubarb TSV/XML/JSON, Moho .dat, Papagayo .pgo, TextGrid")
    p.add_argument("--timeline-fps", type=number(1, 1000, unit="frames per second"), default=24.0,
                   help="frame rate of frame-based timeline files")
    add_fit_options(p)
    p.add_argument("--size", type=parse_size, help=f"window size {SIZE_HELP} (default: the photo's, up to 1280x720)")
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default en-us)")
    p.add_argument("--rate", type=words_per_minute, default=175, help="speaking rate, words per minute (default 175)")
    p.add_argument("--fps", type=number(1, 240, unit="frames per second"), default=60.0,
                   help="most frames per second drawn, 1-240 (default 60)")
    p.add_argument("--wireframe", action="store_true", help="start with the wireframe overlay on")
    p.add_argument("--no-blinks", action="store_true")
    p.add_argument("--no-idle", action="store_true")
    p.add_argument("--motion", choices=("none", "subtle", "lively"), default="subtle",
                   help="idle gaze and speech-driven head and brow motion (default subtle)")
    p.add_argument("--expression-ramp", type=number(0, 10_000, integer=True, unit="ms"), default=250, metavar="MS",
                   help="time an inline [tag]'s expression takes to come, ms (default 250)")
    p.add_argument("--seed", type=seed, default=0, help="seed of blinks and idle motion (0 to 2**32-1)")
    p.add_argument("--exit-at-end", action="store_true", help="close the window when the utterance ends")
    _sound_args(p)
    p.set_defaults(func=_cmd_play)

    k = sub.add_parser("kiosk", help="a long-running talking head that says what it is sent (stdin, HTTP)",
                       description="Idle, blink, and say each line of standard input and each POST /say, in "
                                   "order. HTTP API on loopback: POST /say {\"text\": ...}, GET /status, "
                                   "POST /stop, GET /health; GET / is the face in a browser (any screen on the "
                                   "network with --allow-remote), /operator the queue and a text box.")
    k.add_argument("photo", nargs="?", help="photo of a frontal face (or use --camera)")
    add_fit_options(k)
    k.add_argument("--camera", help="camera N, or a video file: the face looks at the visitor it shows; "
                                    "without a PHOTO the face itself is taken from it too (F refits)")
    k.add_argument("--no-look", action="store_true", help="with --camera: do not follow the visitor")
    k.add_argument("--mirror", action="store_true",
                   help="with nothing to say, the face mirrors the visitor the camera shows (--camera, "
                        "default camera 0); a /say takes over and hands back")
    k.add_argument("--camera-mirror", action="store_true", help="the camera mirrors its frames (selfie view)")
    k.add_argument("--motion", choices=("none", "subtle", "lively"), default="subtle",
                   help="idle gaze and speech-driven head and brow motion (default subtle)")
    k.add_argument("--expression-ramp", type=number(0, 10_000, integer=True, unit="ms"), default=250, metavar="MS",
                   help="time an inline [tag]'s expression takes to come and go, ms (default 250)")
    k.add_argument("--port", type=number(0, 65535, integer=True), default=8765, help="HTTP port (default 8765; 0 picks a free one)")
    k.add_argument("--host", default="127.0.0.1", help="HTTP address (default 127.0.0.1)")
    k.add_argument("--allow-remote", action="store_true",
                   help="allow a --host other machines can reach (needs --token or FACEMAP_TOKEN)")
    k.add_argument("--token", help="token that /say, /stop, /status and the operator page need "
                                   "(default: $FACEMAP_TOKEN; required with --allow-remote)")
    k.add_argument("--cors", metavar="ORIGIN", help="let pages from this one origin call the API "
                                                    "(e.g. https://example.org; default: none)")
    k.add_argument("--no-http", action="store_true", help="standard input only")
    k.add_argument("--headless", action="store_true", help="no window: render offscreen (sound still plays)")
    k.add_argument("--record", type=video_path,
                   help="write what was shown (idle included, in wall-clock time) and said to this MP4 at the end")
    k.add_argument("--record-fps", type=number(1, 120, unit="frames per second"), default=25.0,
                   help="frame rate of --record, 1-120 (default 25)")
    k.add_argument("--size", type=parse_video_size,
                   help=f"window / recording size {VIDEO_SIZE_HELP} (default: the photo's, up to 1280x720)")
    k.add_argument("--fps", type=number(1, 240, unit="frames per second"), default=30.0,
                   help="frames per second drawn, 1-240 (default 30)")
    k.add_argument("--voice", default="en-us", help="default espeak-ng voice (default en-us)")
    k.add_argument("--rate", type=words_per_minute, default=175, help="default speaking rate, words per minute")
    k.add_argument("--max-queue", type=number(1, 10_000, integer=True), default=16,
                   help="utterances that may wait, 1-10000 (default 16)")
    k.add_argument("--max-chars", type=number(1, 5000, integer=True), default=1000,
                   help="longest text accepted, 1-5000 characters (default 1000)")
    k.add_argument("--no-idle", action="store_true", help="no blinks or idle motion")
    k.add_argument("--seed", type=seed, default=0, help="seed of blinks and idle motion (0 to 2**32-1)")
    k.add_argument("--exit-on-eof", action="store_true",
                   help="when standard input ends, finish what is queued and exit")
    k.add_argument("--verbose", action="store_true", help="log every request and utterance to stderr")
    _sound_args(k)
    k.set_defaults(func=_cmd_kiosk)

    e = sub.add_parser("edit", help="correct a fit by dragging wireframe nodes in a window",
                       description="Drag nodes with the left mouse button; S saves (atomically), U undoes, "
                                   "W toggles the wireframe, Q/Esc quits.")
    e.add_argument("photo", help="the photo the fit belongs to")
    add_fit_options(e)
    e.add_argument("-o", "--output", required=True, help="corrected fit.json to write on S")
    e.add_argument("--size", type=parse_size, help=f"window size {SIZE_HELP}")
    e.set_defaults(func=_cmd_edit)


# ------------------------------------------------------------------ shared


def load_face(photo_path: str, fit_path: str | None, refit: bool = False, face: int = 0):
    """(photo BGR, Fit) from a photo and its fit.json, or a fit made now."""
    from ..face import load_photo_and_fit

    return load_photo_and_fit(photo_path, fit_path, refit=refit, face=face)


def _output(args, *, time_source=time.monotonic):
    from ..live.audio_out import AudioConfig, open_output

    device = args.device
    if device is not None and device.isdigit():
        device = int(device)
    cfg = AudioConfig(device=device, latency=args.latency)
    return open_output(cfg, sound=not args.no_sound, time_source=time_source)



# -------------------------------------------------------------------- play


def _cmd_play(args) -> int:
    from ..live.player import Player, run_window, utterance_from_audio, utterance_from_text, utterance_from_timeline
    from ..rig.cache import cached_rig  # the stored rig of this face, or a new one

    sources = [n for n, v in (("TEXT", args.text), ("--timeline", args.timeline)) if v is not None]
    if args.audio is not None and args.timeline is None:
        sources.append("--audio")
    if len(sources) != 1:
        raise FacemapError("give one of TEXT, --audio WAV [--text ...] or --timeline FILE [--audio WAV]"
                           + (f" (got {', '.join(sources)})" if sources else ""))
    if args.transcript is not None and (args.audio is None or args.timeline is not None):
        raise FacemapError("--text is the transcript of --audio; to speak a text give it as TEXT")
    if not Path(args.photo).exists():
        raise FacemapError(f"{args.photo}: no such file")
    if not 0 <= args.expression_ramp <= 10_000:
        raise FacemapError(f"--expression-ramp must be 0-10000 ms, got {args.expression_ramp}")
    kw = dict(blinks=not args.no_blinks, idle=not args.no_idle, seed=args.seed, motion=args.motion)
    if args.text is not None:
        utt = utterance_from_text(read_text_arg(args.text), voice=args.voice, rate=args.rate,
                                  expression_ramp=args.expression_ramp, **kw)
    elif args.timeline is not None:
        utt = utterance_from_timeline(args.timeline, args.audio, timeline_fps=args.timeline_fps,
                                      expression_ramp=args.expression_ramp, **kw)
    else:
        utt = utterance_from_audio(args.audio, read_text_arg(args.transcript), **kw)
    photo, fit = load_face(args.photo, args.fit, args.refit, args.face)
    out = _output(args)
    try:
        player = Player(cached_rig(fit.wireframe), utt, out)
        run_window(player, photo, fit.wireframe, size=args.size, fps=args.fps, overlay=args.wireframe,
                   exit_at_end=args.exit_at_end)
    finally:
        out.close()
    return 0


# ------------------------------------------------------------------- kiosk


def _stdin_reader(session, stop: threading.Event, exit_on_eof: bool, stream=None) -> None:
    """Say each line of ``stream``; at EOF, with ``exit_on_eof``, finish the queue and set ``stop``."""
    from ..live.kiosk import KioskError, QueueFull

    stream = stream if stream is not None else sys.stdin
    if stream is None:  # no standard input at all (a service)
        return
    try:
        for line in stream:
            if stop.is_set():
                return
            text = line.strip()
            if not text:
                continue
            while not stop.is_set():
                try:
                    session.say(text, source="stdin")
                    break
                except QueueFull:
                    time.sleep(0.05)  # standard input waits its turn rather than losing lines
                except KioskError as e:
                    print(f"facemap kiosk: {e}", file=sys.stderr, flush=True)
                    break
    except (OSError, ValueError):  # stdin closed under us
        pass
    if exit_on_eof:
        while not stop.is_set() and not session.wait_idle(timeout=0.2):
            pass
        stop.set()


def _cmd_kiosk(args) -> int:
    from ..live.audio_out import AudioOutput
    from ..face import Face
    from ..live.kiosk import KioskConfig, KioskSession, Recorder, run_window
    from ..live.kiosk_http import check_bind, check_origin, check_token, make_server
    from ..rig.cache import cached_rig  # the stored rig of this face, or a new one

    if args.mirror and args.camera is None:
        args.camera = "0"
    if args.photo is None and args.camera is None:
        raise FacemapError("give a PHOTO, --camera N|VIDEO, or both (the face from the photo, looking at the "
                           "camera's visitor)")
    if args.photo is None and args.fit:
        raise FacemapError("--fit goes with a PHOTO; a --camera face is fitted live")
    token = args.token if args.token is not None else (os.environ.get("FACEMAP_TOKEN") or None)
    if not args.no_http:
        check_bind(args.host, args.allow_remote)  # before the slow parts: a refused address fails at once
        check_token(args.host, token)
        check_origin(args.cors)
    try:
        cfg = KioskConfig(max_queue=args.max_queue, max_text_chars=args.max_chars, voice=args.voice, rate=args.rate,
                          seed=args.seed, idle=not args.no_idle, motion=args.motion,
                          expression_ramp=args.expression_ramp)
    except ValueError as e:
        raise FacemapError(str(e).replace("KioskConfig.expression_ramp", "--expression-ramp")) from None
    if not 1 <= args.fps <= 240:
        raise FacemapError(f"--fps must be 1-240, got {args.fps}")
    from ..speech import synthesize

    synthesize("a", voice=cfg.voice, rate=cfg.rate)  # an unknown --voice fails now, before any device opens

    live = camera = looker = None
    if args.camera is not None:
        from ..live.camera import Camera, LiveFace, LookConfig, VisitorTracker

        camera = Camera(args.camera)
        if args.mirror:
            camera.grab()  # a video that opens but has no frame fails now, in one line
        elif not args.no_look:
            looker = VisitorTracker(camera, config=LookConfig(mirror=args.camera_mirror))
    if args.photo is None:
        live = LiveFace(camera)
        photo, fit = live.capture()
    else:
        photo, fit = load_face(args.photo, args.fit, args.refit, args.face)
    face = Face(photo, fit, cached_rig(fit.wireframe))
    mirror = None
    if args.mirror:
        from ..live.kiosk.mirror import Mirror, MirrorConfig
        from ..track.calcache import cached_calibration

        # how the tracker sees this face (a few seconds, once): the mirrored mouth then opens as far
        mirror = Mirror(camera, face.rig, config=MirrorConfig(flip=not args.camera_mirror),
                        calibration=cached_calibration(photo, fit, face.rig),
                        look=LookConfig(mirror=args.camera_mirror))
        if not args.no_look:
            looker = mirror  # the eyes pursue the visitor it tracks while the face speaks

    from ..video import output_size

    size = args.size or output_size(fit, None, limit=(1280, 720))
    if args.record and (size[0] % 2 or size[1] % 2):
        raise FacemapError(f"--record needs an even --size, got {size[0]}x{size[1]}")

    out = _output(args)
    recorder = Recorder(args.record_fps, out.sample_rate) if args.record else None
    log = (lambda name, info: print(f"facemap kiosk: {info['id']} {name}: {info['text']!r}", file=sys.stderr,
                                    flush=True)) if args.verbose else None
    session = KioskSession(face, out, config=cfg, recorder=recorder, on_event=log, looker=looker, mirror=mirror)
    if mirror is not None:
        mirror.start()
    elif looker is not None:
        looker.start()
    stop = threading.Event()
    stopped_by: list[int] = []
    server = None
    old_handlers = {}
    try:
        if not args.no_http:
            server = make_server(session, args.host, args.port, allow_remote=args.allow_remote,
                                 verbose=args.verbose, token=token, cors=args.cors).start()
        if isinstance(out, AudioOutput) and args.headless:
            out.wait_running(timeout=3.0)  # a just-opened device may sit still a while
        def on_signal(signum, frame) -> None:  # end as the window or EOF would, then exit 128 + signum
            stopped_by.append(signum)
            stop.set()

        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            old_handlers[sig] = signal.signal(sig, on_signal)
        where = f"listening on {server.url}; the face at {server.url}/, the operator page at /operator" \
            if server else "reading standard input"
        print(f"facemap kiosk: {where}; sound: {out.describe()}", file=sys.stderr, flush=True)
        threading.Thread(target=_stdin_reader, args=(session, stop, args.exit_on_eof), name="kiosk-stdin",
                         daemon=True).start()

        def refit() -> None:
            if live is None:
                return

            def on_face(p, f) -> None:
                rig = cached_rig(f.wireframe)
                if mirror is not None:  # the visitor drives the new face, seen as the tracker sees it
                    from ..track.calcache import cached_calibration

                    mirror.set_rig(rig, cached_calibration(p, f, rig))
                session.set_face(Face(p, f, rig))
                print("facemap kiosk: new face from the camera", file=sys.stderr, flush=True)

            live.refit_async(on_face)

        if args.headless:
            _headless(session, stop, size=size, fps=args.fps)
        else:
            import glfw

            def settle(win, press, n) -> None:
                # Opening the window can hold the GIL long enough to underrun a just-opened
                # device; wait, once, until it plays steadily before the first text is said.
                if n == 1 and isinstance(out, AudioOutput):
                    out.wait_running(timeout=3.0)

            run_window(session, stop=stop, size=size, fps=args.fps, keys={glfw.KEY_F: refit}, on_frame=settle)
    finally:
        stop.set()
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        if server is not None:
            server.close()
        session.close()
        out.close()
        if mirror is not None:
            mirror.close()
        elif looker is not None:
            looker.close()
        if live is not None:
            live.close()
        elif camera is not None:
            camera.close()
    if recorder is not None:
        path = recorder.write(args.record, session.faces, size=size)
        print(f"facemap kiosk: wrote {path} ({recorder.n_frames / recorder.fps:.2f} s)", file=sys.stderr)
    if stopped_by:
        print(f"facemap kiosk: stopped by {signal.Signals(stopped_by[0]).name}", file=sys.stderr)
        return 128 + stopped_by[0]
    return 0


def _headless(session, stop: threading.Event, *, size, fps: float) -> None:
    """Offscreen: each frame drawn (not read back: nobody looks), a renderer per face."""
    from render.offscreen import OffscreenRenderer

    from ..live.kiosk import run_headless
    from ..mapping.iris import irises_for

    renderers: dict[int, OffscreenRenderer] = {}

    def render(fs) -> None:
        r = renderers.get(fs.face)
        if r is None:
            for old in renderers.values():
                old.close()
            renderers.clear()
            f = session.faces[fs.face]
            r = renderers[fs.face] = OffscreenRenderer(f.photo, f.fit.wireframe, size=size,
                                                       irises=irises_for(f.photo, f.fit.wireframe))
        r.draw(fs.nodes)

    try:
        run_headless(session, fps=fps, stop=stop, render=render)
    finally:
        for r in renderers.values():
            r.close()


# -------------------------------------------------------------------- edit


def _cmd_edit(args) -> int:
    from ..live.editor import EditorWindow

    photo, fit = load_face(args.photo, args.fit, args.refit, args.face)
    with EditorWindow(photo, fit, args.output, size=args.size) as ed:
        saved = ed.run()
    if saved is not None:
        print(f"wrote {saved}")
    return 0
