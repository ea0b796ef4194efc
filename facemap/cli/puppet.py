"""``facemap puppet``: a person's performance, from a video or a camera, drives the photo.

``facemap puppet PHOTO DRIVER.mp4 -o OUT.mp4 [--controls-out track.json] [--neutral-frame N]``
    Frame i of OUT shows frame i of the driver's performance, at the
    driver's fps, with the driver's sound.
``facemap puppet PHOTO --camera [DEVICE|VIDEO]``
    Live, in a window: the face copies whoever is in front of the camera
    (a video file stands in for a camera).  Q/Esc quits.
"""

from __future__ import annotations

import argparse

from ..errors import FacemapError
from .args import VIDEO_SIZE_HELP, add_fit_options, parse_video_size, video_path

__all__ = ["add_commands"]


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("puppet", help="a video (or a camera) of a person drives the face",
                       description="Track the face in DRIVER (BlazeFace + Face Mesh), retarget its mouth, "
                                   "lids, brows, gaze and head onto the photo's face, and render it frame for "
                                   "frame at the driver's fps with the driver's sound; or, with --camera, live "
                                   "in a window.")
    p.add_argument("photo", help="photo of a frontal face")
    p.add_argument("driver", nargs="?", help="driver video (its first frame, or --neutral-frame, is the neutral face)")
    p.add_argument("-o", "--output", type=video_path, help="video to write: .mp4 (or .mov, .mkv, .m4v)")
    p.add_argument("--camera", nargs="?", const="0", metavar="DEVICE|VIDEO",
                   help="drive live from a camera (number, default 0) or a video file, in a window")
    p.add_argument("--controls-out", metavar="TRACK.json",
                   help="also write the control track (JSON; replay it with facemap animate --controls)")
    p.add_argument("--neutral-frame", type=int, default=0, metavar="N",
                   help="driver frame with the neutral face the motion is measured from (default 0)")
    p.add_argument("--frames", type=int, metavar="N", help="use only the driver's first N frames")
    p.add_argument("--no-head", action="store_true", help="keep the head still")
    p.add_argument("--no-gaze", action="store_true", help="keep the eyes looking ahead")
    p.add_argument("--no-calibrate", action="store_true",
                   help="skip measuring how the tracker sees the photo's face (faster start; the "
                        "mouth then opens a little less than the driver's)")
    p.add_argument("--no-detail", action="store_true",
                   help="the controls alone: leave out the shape detail (what the driver's jaw line, nose and "
                        "mouth do beyond them)")
    p.add_argument("--no-sound", action="store_true", help="leave the driver's sound out")
    add_fit_options(p)
    p.add_argument("--size", type=parse_video_size,
                   help=f"video or window size {VIDEO_SIZE_HELP} (default: the photo's, up to 1920x1080)")
    p.add_argument("--msaa", type=int, choices=(0, 4), default=0)
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress bar (there is none anyway when stderr is not a terminal, or for work under "
                        "a second)")
    p.set_defaults(func=_cmd_puppet)


def _config(args):
    from ..track import RetargetConfig

    if args.neutral_frame < 0:
        raise FacemapError(f"--neutral-frame must be >= 0, got {args.neutral_frame}")
    return RetargetConfig(neutral_frame=args.neutral_frame, head=not args.no_head, gaze=not args.no_gaze,
                          detail=not args.no_detail)


def _check_args(args) -> None:
    if args.camera is not None:
        if args.driver or args.output:
            raise FacemapError("--camera drives the face live in a window: give no DRIVER video and no -o")
        if args.controls_out:
            raise FacemapError("--controls-out needs a DRIVER video (not --camera)")
        return
    if not args.driver:
        raise FacemapError("give a DRIVER video (or --camera)")
    if not args.output:
        raise FacemapError("give the video to write as -o OUT.mp4")
    if args.frames is not None and args.frames < 1:
        raise FacemapError(f"--frames must be >= 1, got {args.frames}")
    if args.controls_out:
        from ..files import check_output

        if not args.controls_out.lower().endswith(".json"):
            raise FacemapError(f"{args.controls_out}: the control track is JSON; name it .json")
        check_output(args.controls_out, mkdir=bool(getattr(args, "mkdir", False)))


def _cmd_puppet(args) -> int:
    _check_args(args)
    cfg = _config(args)
    if args.camera is not None:
        from ..track.live import run_camera_puppet

        return run_camera_puppet(args, cfg)
    return _puppet_file(args, cfg)


def _puppet_file(args, cfg) -> int:
    from render.context import rasterise_in_calling_thread

    from ..video.export import ExportError, decode_audio
    from ..face import load_photo_and_fit
    from ..rig.cache import cached_rig
    from ..track import Tracker, TrackerConfig, track_video
    from ..track.puppet import (
        TrackAhead,
        count_frames,
        drive,
        render_driven,
    )
    from ..track.calcache import cached_calibration
    from ..track.tracker import DriverError, read_video_frames, video_fps
    from ..track.trackfile import write_track
    from ..video import VideoSettings, render_video

    # the driver first: a bad video fails before the photo is fitted
    n = count_frames(args.driver)
    if args.frames is not None:
        n = min(n, args.frames)
    fps = video_fps(args.driver)
    if not 1 <= fps <= 120:
        raise DriverError(f"{args.driver}: its frame rate {fps:g} fps is outside 1-120")
    if cfg.neutral_frame >= n:
        raise DriverError(f"--neutral-frame {cfg.neutral_frame} is past the driver's last frame ({n - 1})")
    if Tracker(TrackerConfig(gaze=False)).step(next(read_video_frames(args.driver, max_frames=1))) is None:
        raise DriverError(f"{args.driver}: no face in the first frame (the driver's neutral); "
                          "start the video on a frontal face")
    audio = rate = None
    if not args.no_sound:
        try:
            pcm = decode_audio(args.driver, sample_rate=48000)
        except ExportError:
            pcm = None  # no sound stream (this ffmpeg reports that as an error): picture only
        if pcm is not None:
            audio, rate = pcm
    settings = VideoSettings(fps=fps, size=args.size, msaa=args.msaa)
    rasterise_in_calling_thread()  # before the first context (the calibration's) is made
    from .progress import progress_bar

    bar = progress_bar(args, unit="frame", desc="puppet", total=n)
    try:
        if cfg.neutral_frame == 0:
            # one pass: the driver is tracked on a thread while the face is fitted, calibrated
            # and drawn, each frame as soon as it is tracked
            ahead = TrackAhead(args.driver, n, config=TrackerConfig(gaze=not args.no_gaze))
            try:
                photo, fit = load_photo_and_fit(args.photo, args.fit, refit=args.refit)
                rig = cached_rig(fit.wireframe)
                cal = None if args.no_calibrate else cached_calibration(photo, fit, rig)
                frames, lost = render_driven(args.output, photo, fit, rig, ahead, fps=fps, config=cfg,
                                             calibration=cal, audio=audio, sample_rate=rate, settings=settings,
                                             progress=bar.update_to)
            finally:
                ahead.close()
        else:
            # the neutral lies ahead: track the whole driver first
            driver = track_video(args.driver, max_frames=n, config=TrackerConfig(gaze=not args.no_gaze))
            photo, fit = load_photo_and_fit(args.photo, args.fit, refit=args.refit)
            rig = cached_rig(fit.wireframe)
            cal = None if args.no_calibrate else cached_calibration(photo, fit, rig)
            frames = drive(rig, driver, config=cfg, calibration=cal)
            lost = int((~driver.found).sum())
            render_video(args.output, photo, fit, frames.control_track(), duration_ms=frames.duration_ms,
                         audio=audio, sample_rate=rate, settings=settings, rig=rig,
                         progress=bar.update_to, detail=frames.detail)
    finally:
        bar.close()
    if args.controls_out:
        write_track(args.controls_out, frames)
    note = f", face lost in {lost} frames (held)" if lost else ""
    print(f"wrote {args.output} ({len(frames)} frames at {frames.fps:g} fps{', with sound' if audio is not None else ''}"
          f"{note})" + (f" and {args.controls_out}" if args.controls_out else ""))
    return 0


def animate_controls(args) -> int:
    """``facemap animate PHOTO --controls TRACK.json``: replay a control track on a face."""
    from ..face import load_photo_and_fit
    from ..speech import read_audio
    from ..track.trackfile import read_track
    from ..video import VideoSettings, render_video

    if args.timeline:
        raise FacemapError("give either --timeline or --controls, not both")
    frames = read_track(args.controls)  # before fitting: a bad track fails fast
    audio = rate = None
    if args.audio:
        audio, rate = read_audio(args.audio)
    photo, fit = load_photo_and_fit(args.photo, args.fit, refit=args.refit)
    render_video(args.output, photo, fit, frames.control_track(), duration_ms=frames.duration_ms, audio=audio,
                 sample_rate=rate, settings=VideoSettings(fps=frames.fps, size=args.size, msaa=args.msaa),
                 detail=None if args.no_detail else frames.detail)
    print(f"wrote {args.output} ({len(frames)} frames at {frames.fps:g} fps)")
    return 0
