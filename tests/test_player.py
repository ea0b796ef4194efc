"""``facemap play``: frames follow the clock, keys, the CLI, and the real audio path.

The window tests run under Xvfb (``xvfb_display`` from conftest).  A
``FrameRecord`` is kept for every drawn frame: the clock time the mouth was
posed for, the controls drawn, and the clock right after the buffer swap.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from facemap.live.clocks import ManualClock, WallOutput
from facemap.store.fitfile import Fit, save_fit
from facemap.live.player import Player, Utterance, run_window, utterance_from_text
from facemap.rig import Rig

from _audio import run_python

pytestmark = pytest.mark.window

FPS = 60.0


@pytest.fixture(scope="module")
def face(astronaut):
    photo, wf = astronaut
    fit = Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2), np.float32))
    return photo, fit, Rig(wf)


@pytest.fixture(scope="module")
def hello():
    return utterance_from_text("Hello there, Bob.", seed=3)


def _frames_behind(frames, duration):
    """Per drawn frame: how far the clock had run on when it was shown, in frames drawn meanwhile.

    A frame posed from the clock when it is drawn has been overtaken by less
    than one frame when it is shown: its lag (clock after the swap minus the
    clock it was posed for) is at most the clock's step to the next frame.
    That holds at any frame rate, so it is a check a busy machine passes too
    (how many frames a second it manages is the benchmark's business).
    """
    t = np.array([f.t for f in frames])
    shown = np.array([np.nan if f.t_shown is None else f.t_shown for f in frames])
    step = np.diff(t)
    on = (t[:-1] < duration) & np.isfinite(shown[:-1]) & (step > 0)
    return (shown[:-1][on] - t[:-1][on]) / step[on], shown[:-1][on] - t[:-1][on]


def _check_frames_follow_clock(frames, track, duration, fps):
    assert len(frames) >= 2, f"only {len(frames)} frames for {duration:.2f} s"
    t = np.array([f.t for f in frames])
    assert np.all(np.diff(t) >= 0), "the clock went backwards"
    assert t[-1] == pytest.approx(duration, abs=1e-6)
    for f in frames:  # the mouth drawn is the track at the clock's time
        np.testing.assert_array_equal(f.controls, track.sample(f.t * 1000.0))
    # ... and that time is less than one frame behind the sound when the frame is shown.
    behind, lag = _frames_behind(frames, duration)
    assert np.all(lag >= 0)
    assert behind.size and behind.max() <= 1.0 + 1e-6, f"shown {behind.max():.2f} frames late"


@pytest.mark.realtime
def test_frames_follow_the_wall_clock(xvfb_display, face, hello):
    photo, fit, rig = face
    runs = []
    # Every run must follow the clock; a run a busy machine stalled through (a handful of frames for the
    # whole utterance) is played again, up to three times, for the check that needs frames all along.
    while len(runs) < 3 and (not runs or len(runs[-1]) < 0.25 * hello.duration * FPS):
        player = Player(rig, hello, WallOutput(), record=True)
        shown = run_window(player, photo, fit.wireframe, size=(320, 320), fps=FPS, exit_at_end=True,
                           max_seconds=10)
        frames = player.frames
        assert shown == len(frames)
        _check_frames_follow_clock(frames, hello.track, hello.duration, FPS)
        # The wall clock is the monotonic clock: frame times match it (typically within 0.1 ms).
        wall = np.array([f.wall for f in frames]) - frames[0].wall
        t = np.array([f.t for f in frames]) - frames[0].t
        on = t < hello.duration - frames[0].t - 1e-6
        # (each pair is read a few statements apart; a loaded machine may preempt in between now and then)
        assert np.median(np.abs(wall[on] - t[on])) < 0.005 and np.abs(wall[on] - t[on]).max() < 0.5
        runs.append(frames)
    frames = max(runs, key=len)
    jaw = np.array([f.controls[0] for f in frames])
    assert jaw.max() > 0.2 and jaw.min() < 0.05, "the mouth should open and close"


def test_keys_pause_replay_overlay_quit(xvfb_display, face):
    import glfw

    photo, fit, rig = face
    utt = utterance_from_text("One two three four five.", seed=1)
    player = Player(rig, utt, WallOutput(), record=True)
    seen = {}

    def on_frame(win, press, n):
        if n == 5:
            press(glfw.KEY_SPACE)
            seen["paused_at"] = player.clock()
        elif n == 15:
            seen["still"] = player.clock()
            press(glfw.KEY_SPACE)
        elif n == 30:
            seen["before_replay"] = player.clock()
            press(glfw.KEY_R)
            seen["after_replay"] = player.clock()
            press(glfw.KEY_W)
            seen["overlay"] = win.overlay
        elif n == 35:
            press(glfw.KEY_Q)

    shown = run_window(player, photo, fit.wireframe, size=(256, 256), fps=FPS, on_frame=on_frame, max_seconds=10)
    assert shown == 35
    assert seen["still"] == pytest.approx(seen["paused_at"], abs=1e-9)  # paused for 10 frames
    assert seen["before_replay"] > seen["still"]
    assert seen["after_replay"] < min(0.05, seen["before_replay"] / 2)  # R starts again from the first sample
    assert seen["overlay"] is True


def test_timeline_without_sound_plays_on_the_wall_clock(tmp_path):
    from facemap.live.player import utterance_from_timeline

    tl = tmp_path / "cues.tsv"
    tl.write_text("0.00\tX\n0.10\tD\n0.30\tA\n0.40\tX\n")
    utt = utterance_from_timeline(tl, blinks=False, idle=False)
    assert utt.audio is None and utt.duration == pytest.approx(0.4)
    clock = ManualClock()
    p = Player(None, utt, WallOutput(time_source=clock), time_source=clock)
    p.start()
    assert p.playback.kind == "wall"
    clock.advance(0.2)
    assert p.clock() == pytest.approx(0.2)
    assert p.controls_at(0.2)[0] > 0.3  # D: wide open
    clock.advance(1)
    assert p.done and p.clock() == pytest.approx(0.4)


def test_recording_and_timeline_with_sound(tmp_path):
    from facemap.live.player import utterance_from_audio, utterance_from_timeline
    from facemap.speech import synthesize, write_wav

    sp = synthesize("Hello there, Bob.")
    wav = tmp_path / "hello.wav"
    write_wav(wav, sp.audio, sp.sample_rate)
    utt = utterance_from_audio(wav, "Hello there, Bob.")  # aligned to the transcript
    assert utt.duration == pytest.approx(sp.audio.size / sp.sample_rate)
    np.testing.assert_array_equal(utt.audio, sp.audio)
    assert utt.track.column("jaw_open").max() > 0.3
    tl = tmp_path / "cues.tsv"
    tl.write_text("0.00\tX\n0.20\tD\n0.50\tX\n")
    both = utterance_from_timeline(tl, wav)
    assert both.duration == pytest.approx(utt.duration) and both.sample_rate == sp.sample_rate


def test_utterance_validation():
    with pytest.raises(ValueError, match="duration"):
        Utterance(track=None, duration=0)
    with pytest.raises(ValueError, match="together"):
        Utterance(track=None, duration=1, audio=np.zeros(3, np.int16))


# ------------------------------------------------------------------ CLI


@pytest.fixture(scope="module")
def fit_file(face, tmp_path_factory):
    photo, fit, _ = face
    d = tmp_path_factory.mktemp("play")
    import cv2

    cv2.imwrite(str(d / "face.png"), photo)
    save_fit(fit, d / "fit.json")
    return d / "face.png", d / "fit.json"


@pytest.mark.parametrize("argv,message", [
    (["missing.jpg", "Hi."], "missing.jpg: no such file"),
    (["{photo}"], "give one of TEXT"),
    (["{photo}", "Hi.", "--timeline", "x.tsv"], "give one of TEXT"),
    (["{photo}", "   "], "text is empty"),
    (["{photo}", "Hi.", "--voice", "xx-nope"], "unknown espeak-ng voice 'xx-nope'"),
    (["{photo}", "--audio", "missing.wav"], "missing.wav: no such audio file"),
])
def test_play_cli_errors(fit_file, capsys, argv, message):
    from facemap.cli.main import main

    photo, fit = fit_file
    argv = [a.replace("{photo}", str(photo)) for a in argv]
    assert main(["play", *argv, "--fit", str(fit), "--no-sound"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("facemap: error:") and message in err[-1], err


def test_play_cli_runs_to_the_end(xvfb_display, fit_file, capsys):
    from facemap.cli.main import main

    photo, fit = fit_file
    assert main(["play", str(photo), "Hi.", "--fit", str(fit), "--no-sound", "--exit-at-end",
                 "--size", "200x200"]) == 0


# --------------------------------------------------------- real audio path


def test_frames_follow_the_audio_clock(xvfb_display, pulse_env, fit_file):
    """Through a PulseAudio null sink: the mouth follows samples actually played."""
    photo, fit = fit_file
    env = dict(pulse_env, DISPLAY=os.environ["DISPLAY"])
    r = run_python(f"""
        import json, numpy as np
        from facemap.live.audio_out import open_output, AudioOutput
        from facemap.cli.live import load_face
        from facemap.live.player import Player, run_window, utterance_from_text
        from facemap.rig import Rig
        photo, fit = load_face({str(photo)!r}, {str(fit)!r})
        utt = utterance_from_text("Hello there, Bob.", seed=3)
        out = open_output()
        assert isinstance(out, AudioOutput), out.describe()
        runs = []
        # A run a busy machine stalled through (too few frames to fit a slope) or starved the device in
        # (the clock, samples heard, then rightly falls behind the wall clock) is played again, up to 4 times.
        def paced(run):
            return run["fit_points"] >= 10 and abs(run["slope"] - 1.0) <= 0.03
        while len(runs) < 4 and not (runs and paced(runs[-1])):
            u0 = out.underflows
            p = Player(Rig(fit.wireframe), utt, out, record=True)
            run_window(p, photo, fit.wireframe, size=(320, 320), fps={FPS}, exit_at_end=True, max_seconds=10)
            fr = p.frames
            ok = all(np.array_equal(f.controls, utt.track.sample(f.t * 1000)) for f in fr)
            t = np.array([f.t for f in fr]); wall = np.array([f.wall for f in fr])
            on = (t > 0.05) & (t < utt.duration - 0.05)
            slope = float(np.polyfit(wall[on], t[on], 1)[0]) if on.sum() >= 3 else None
            sh = np.array([np.nan if f.t_shown is None else f.t_shown for f in fr]); step = np.diff(t)
            k = (t[:-1] < utt.duration) & np.isfinite(sh[:-1]) & (step > 0)
            behind = (sh[:-1][k] - t[:-1][k]) / step[k]
            runs.append({{"n": len(fr), "ok": ok, "slope": slope, "fit_points": int(on.sum()),
                         "duration": utt.duration, "last": float(t[-1]), "mono": bool(np.all(np.diff(t) >= 0)),
                         "behind": float(behind.max()) if behind.size else None,
                         "underflows": out.underflows - u0}})
        print(json.dumps({{"runs": runs}}))
        out.close()
    """, env)
    for run in r["runs"]:
        assert run["ok"] and run["mono"], r
        assert run["n"] >= 2, r  # (the frame rate a machine manages is bench/'s business)
        assert run["last"] == pytest.approx(run["duration"], abs=1e-3), r
        assert run["behind"] is not None and run["behind"] <= 1.0 + 1e-6, r  # shown before the next frame's time
        assert run["slope"] is None or run["slope"] < 1.03, r  # never ahead of the sound
    last = r["runs"][-1]  # the first run that kept pace, or the fourth
    assert last["fit_points"] >= 10 and last["slope"] == pytest.approx(1.0, abs=0.03), r  # the sound's pace
