"""Rest at both ends of every video: lead-in, tail, settled mouth, exact neutral end frames.

The pure pass (``facemap.speech.rest``) is tested on control values; the video
test decodes a rendered MP4 and compares its first and last two frames with
the renderer's rest frame.  Tolerance: H.264 at the export's settings (crf 20,
yuv420p) alone moves the textured astronaut by about 3/255 on average, so the
codec's noise is measured in the test (the rest frame encoded on its own):
an end frame must be within that noise + 0.5/255 of the rest render (mouth
box: its noise + 1/255); a frame mid-word is more than 8/255 further away in
the mouth box.  Before encoding, the end frames equal the rest render to
within 1/255 at every pixel.  Nothing
here depends on how a pose looks, only on rest looking like rest.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, neutral
from facemap.video.export import frame_count, probe, write_mp4
from facemap.speech import MouthShape, idle_motion, Phoneme, PhonemeTimeline, ShapeTimeline, synthesize
from facemap.speech.rest import SETTLE_TOL, RestEnds, pad_audio, rest_ends, rest_frames
from facemap.speech.visemes import MOUTH_INDEX

_HEAD = [CONTROL_NAMES.index(n) for n in ("head_dx", "head_dy", "head_roll", "blink_l", "blink_r")]

# Ends on a wide-open vowel with no closing silence: the old track ended mid-word.
OPEN_END = PhonemeTimeline.from_tuples([(0, 80, Phoneme.M), (80, 260, Phoneme.AA), (260, 330, Phoneme.W),
                                        (330, 600, Phoneme.AA)])
SHAPES = ShapeTimeline.from_tuples([(0, 120, MouthShape.X), (120, 300, MouthShape.D), (300, 420, MouthShape.F)])


def _frames(r):
    return r.track.sample(r.frame_times)


@pytest.mark.parametrize("fps", [10, 24, 25, 30, 60, 120])
@pytest.mark.parametrize("timeline", [OPEN_END, SHAPES], ids=["phonemes", "shapes"])
def test_first_and_last_two_frames_are_exactly_neutral(fps, timeline):
    r = rest_ends(timeline, fps=fps, audio_ms=timeline.end, seed=3, idle_scale=5.0, blink_rate=40.0)
    v = _frames(r)
    assert v.shape == (r.n_frames, len(CONTROL_NAMES))
    for k in (0, 1, -2, -1):
        np.testing.assert_array_equal(v[k], neutral())
    # speech starts after the lead-in, the video ends a tail after the mouth settled
    assert rest_frames(r.lead_in, fps) >= 2 and r.lead_in >= min(100, r.lead_in)
    assert r.frame_times[-1] >= r.settle + r.tail
    assert r.settle >= r.lead_in + timeline.end
    assert frame_count(r.duration_ms, fps) == r.n_frames


def test_mouth_settles_before_the_tail_and_nothing_jumps():
    fps = 30
    r = rest_ends(OPEN_END, fps=fps, audio_ms=OPEN_END.end, seed=1)
    v = _frames(r)
    t = r.frame_times
    mouth = np.abs(v[:, MOUTH_INDEX]).max(axis=1)
    assert mouth[(t > r.lead_in + 330) & (t < r.lead_in + 600)].max() > 0.3  # it does open mid-word
    assert mouth[t >= r.settle].max() <= SETTLE_TOL + 1e-6  # settled: only the tail's ease remains
    # The speech is delayed by exactly the lead-in: mid-vowel the mouth is as open as without one.
    late = rest_ends(OPEN_END, fps=fps, audio_ms=OPEN_END.end, rest=RestEnds(lead_in=300), seed=1)
    a = r.track.sample(r.lead_in + 465)[MOUTH_INDEX]
    b = late.track.sample(late.lead_in + 465)[MOUTH_INDEX]
    np.testing.assert_allclose(a, b, atol=1e-3)
    # idle motion fades in and out: frame-to-frame steps stay small
    r = rest_ends(OPEN_END, fps=fps, audio_ms=2000, seed=2, idle_scale=10.0, blinks=False)
    head = _frames(r)[:, CONTROL_NAMES.index("head_roll")]
    raw = idle_motion(r.frame_times, seed=2, scale=10.0)["head_roll"]
    assert np.abs(head).max() > 1.0
    # A raised-cosine fade over 400 ms adds at most pi/2 * amplitude * frame / 400 ms to the
    # motion's own speed per frame; a cut would add the full amplitude (up to 15 deg) at once.
    fade = np.pi / 2 * np.abs(raw).max() * (1000 / fps) / 400
    assert np.abs(np.diff(head)).max() <= np.abs(np.diff(raw)).max() + 1.05 * fade
    assert fade < 0.5 * np.abs(raw).max()


def test_audio_longer_than_the_speech_is_covered():
    r = rest_ends(OPEN_END, fps=30, audio_ms=2500)
    assert r.settle >= r.lead_in + 2500
    assert r.duration_ms >= r.lead_in + 2500 + r.tail


def test_blinks_and_idle_are_at_rest_at_the_ends():
    r = rest_ends(SHAPES, fps=30, audio_ms=6000, seed=5, idle_scale=3.0, blink_rate=50.0)
    v = _frames(r)
    assert v[:, CONTROL_NAMES.index("blink_l")].max() == pytest.approx(1.0, abs=0.05)  # it blinks meanwhile
    np.testing.assert_array_equal(v[[0, 1, -2, -1]][:, _HEAD], 0.0)


def test_lead_in_and_tail_settings():
    assert RestEnds().resolve(30) == (100, 200)
    assert RestEnds().resolve(5) == (201, 201)  # two frames at 5 fps
    assert RestEnds(lead_in=34, tail=500).resolve(30) == (34, 500)
    with pytest.raises(ValueError, match="lead-in of 33 ms is 1 frame"):
        RestEnds(lead_in=33).resolve(30)
    with pytest.raises(ValueError, match="tail of 0 ms is 0 frame"):
        RestEnds(tail=0).resolve(30)
    with pytest.raises(ValueError, match="lead-in must be 0-10000 ms"):
        RestEnds(lead_in=-5)
    with pytest.raises(ValueError, match="whole number"):
        RestEnds(tail=0.5)
    a = pad_audio(np.ones(10, np.int16), 16000, 100)
    assert a.shape == (1610,) and not a[:1600].any() and (a[1600:] == 1).all()


# ------------------------------------------------------------------ video

def _decode(path) -> np.ndarray:
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    meta = next(reader)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader])


def _mouth_box(wf, size, photo_shape):
    """The lips' box (+ a margin) in output pixels (the output is the photo scaled)."""
    sx, sy = size[0] / photo_shape[1], size[1] / photo_shape[0]
    lips = wf.nodes[wf.group("lips")] * np.array([sx, sy])
    x0, y0 = np.floor(lips.min(axis=0)).astype(int) - 3
    x1, y1 = np.ceil(lips.max(axis=0)).astype(int) + 3
    return slice(max(y0, 0), y1), slice(max(x0, 0), x1)


@pytest.mark.gl
def test_speak_video_starts_and_ends_at_the_rest_render(tmp_path, astronaut_face, gl_context):
    from render.offscreen import OffscreenRenderer

    from facemap.store.fitfile import Fit
    from facemap.rig import Rig
    from facemap.video import VideoSettings, render_video

    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2)))
    speech = synthesize("Wow, papa!")
    fps, size = 30, (192, 192)
    r = rest_ends(speech.timeline, fps=fps, audio_ms=speech.duration, seed=0)
    out = tmp_path / "s.mp4"
    render_video(out, photo, fit, r.track, duration_ms=r.duration_ms,
                 audio=pad_audio(speech.audio, speech.sample_rate, r.lead_in), sample_rate=speech.sample_rate,
                 settings=VideoSettings(fps=fps, size=size))
    frames = _decode(out).astype(np.float64)
    assert len(frames) == r.n_frames
    # covers the lead-in, the speech, the settling and the tail
    assert len(frames) >= (r.lead_in + speech.duration + r.tail) * fps / 1000
    info = probe(out)
    assert abs(info["audio"]["duration"] - len(frames) / fps) <= 1.0 / fps + 0.03

    gl_context.make_current()
    with OffscreenRenderer(photo, wf, size=size, context=gl_context) as rr:
        rest_rgba = rr.render(None)
    gl_context.make_current()
    rest = rest_rgba[..., :3].astype(np.float64)
    # The codec's own noise: the rest frame alone through the same encoder.
    write_mp4(tmp_path / "rest.mp4", [rest_rgba] * 4, fps=fps, size=size, n_frames=4)
    coded_rest = _decode(tmp_path / "rest.mp4").astype(np.float64)
    box = _mouth_box(wf, size, photo.shape)
    noise = float(np.abs(coded_rest - rest).mean(axis=(1, 2, 3)).max())
    noise_box = float(np.abs(coded_rest - rest)[:, box[0], box[1]].mean(axis=(1, 2, 3)).max())
    for k in (0, 1, len(frames) - 2, len(frames) - 1):
        d = np.abs(frames[k] - rest)
        assert d.mean() < noise + 0.5, (k, d.mean(), noise)
        assert d[box].mean() < noise_box + 1.0, (k, d[box].mean(), noise_box)
    # ... and the comparison can tell: mid-speech the mouth box is far from rest
    mid = np.abs(frames - rest)[:, box[0], box[1]].mean(axis=(1, 2, 3))
    assert mid.max() > noise_box + 8.0, (mid.max(), noise_box)
    # Before the codec the end frames are the rest render itself.
    rig = Rig(wf)
    with OffscreenRenderer(photo, wf, size=size, context=gl_context) as rr:
        for k in (0, 1, r.n_frames - 2, r.n_frames - 1):
            raw = rr.render(rig.pose(r.track.sample(int(r.frame_times[k]))))[..., :3].astype(np.float64)
            assert np.abs(raw - rest).max() <= 1.0, k
    gl_context.make_current()


@pytest.mark.gl
def test_cli_speak_lead_in_tail(tmp_path, astronaut_face, gl_context):
    from facemap.cli.main import main
    from facemap.store.fitfile import Fit, save_fit

    photo, wf = astronaut_face
    p = tmp_path / "face.png"
    cv2.imwrite(str(p), photo)
    fitj = tmp_path / "fit.json"
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fitj)
    out = tmp_path / "a.mp4"
    args = ["speak", str(p), "Hi.", "--fit", str(fitj), "--size", "64x64", "--fps", "20"]
    try:
        assert main([*args, "-o", str(out), "--lead-in", "300", "--tail", "400"]) == 0
        speech = synthesize("Hi.")
        expect = rest_ends(speech.timeline, fps=20, audio_ms=speech.duration, rest=RestEnds(300, 400))
        assert probe(out)["video"]["frames"] == expect.n_frames
        bad = tmp_path / "b.mp4"
        assert main([*args, "-o", str(bad), "--lead-in", "40"]) == 2  # a usage error: --lead-in too short for --fps
        assert not bad.exists()
    finally:
        gl_context.make_current()
