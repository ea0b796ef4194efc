"""Sound out and clocks: wall clock, the audio clock's arithmetic, the no-device fallback,
and the real audio path through a PulseAudio null sink (paced in real time).

``pulse_env`` (session, tests/conftest.py) starts a private PulseAudio server
with a null sink and gives the environment a subprocess needs to reach it
(PortAudio -> ALSA's pulse plugin -> the server).  PortAudio lists its devices
once, when ``sounddevice`` is imported, so every real-device check runs in a
fresh interpreter with that environment (``_audio.run_python``).
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from facemap.live.audio_out import AudioConfig, AudioOutput, open_output
from facemap.live.clocks import Clock, ManualClock, WallClock, WallOutput, WallPlayback

from _audio import run_python

# ------------------------------------------------------------ wall clock


def test_wall_clock_pauses_and_resumes():
    t = ManualClock(100.0)
    c = WallClock(t)
    assert isinstance(c, Clock)
    assert c.now() == 0.0 and c.playing
    t.advance(1.5)
    assert c.now() == pytest.approx(1.5)
    c.pause()
    t.advance(10)
    assert c.now() == pytest.approx(1.5) and not c.playing
    c.resume()
    t.advance(0.25)
    assert c.now() == pytest.approx(1.75)
    c.restart()
    assert c.now() == 0.0
    with pytest.raises(ValueError, match="cannot go back"):
        t.advance(-1)


def test_wall_clock_not_started():
    t = ManualClock()
    c = WallClock(t, start=False)
    t.advance(5)
    assert c.now() == 0.0 and not c.playing
    c.resume()
    t.advance(1)
    assert c.now() == pytest.approx(1.0)


def test_wall_playback_runs_to_its_duration_and_stops():
    t = ManualClock()
    out = WallOutput(22050, time_source=t)
    pb = out.play(np.zeros(22050, np.int16), 22050)
    assert isinstance(pb, Clock) and pb.duration == pytest.approx(1.0)
    t.advance(0.4)
    assert pb.now() == pytest.approx(0.4) and not pb.done and pb.playing
    pb.pause()
    t.advance(5)
    assert pb.now() == pytest.approx(0.4) and not pb.playing
    pb.resume()
    t.advance(2)
    assert pb.now() == pytest.approx(1.0) and pb.done and not pb.playing
    pb.restart()
    assert pb.now() == 0.0 and not pb.done
    t.advance(0.3)
    pb.stop()
    t.advance(1)
    assert pb.now() == pytest.approx(0.3) and pb.done and pb.stopped


def test_wall_playback_rejects_bad_duration():
    with pytest.raises(ValueError, match="duration"):
        WallPlayback(float("nan"))
    with pytest.raises(ValueError, match="sample rate"):
        WallOutput().play(np.zeros(10, np.int16), 0)


def test_audio_config_validation():
    with pytest.raises(ValueError, match="sample rate"):
        AudioConfig(sample_rate=10)
    with pytest.raises(ValueError, match="latency"):
        AudioConfig(latency=-1)
    with pytest.raises(ValueError, match="latency"):
        AudioConfig(latency="medium")
    with pytest.raises(ValueError, match="blocksize"):
        AudioConfig(blocksize=-5)


# ------------------------------------------------ audio clock, fake device


class _FakeStream:
    """Stands in for sounddevice.OutputStream; the test drives its callback."""

    def __init__(self, sd, *, samplerate, channels, dtype, device, latency, blocksize, callback):
        if channels in sd.refuse_channels:
            raise sd.PortAudioError(f"Invalid number of channels [{channels}]")
        self.sd, self.channels, self.callback = sd, channels, callback
        self.samplerate = samplerate
        self.latency = 0.02
        self.device = 3
        self.started = self.closed = False
        sd.streams.append(self)

    @property
    def time(self) -> float:
        return self.sd.stream_time

    @property
    def active(self) -> bool:
        return self.started and not self.closed

    def start(self):
        self.started = True

    def stop(self):
        self.started = False

    def close(self):
        self.closed = True

    def pump(self, frames: int, dac_delay: float = 0.02) -> np.ndarray:
        """One callback at the current stream time; returns what it wrote."""
        out = np.full((frames, self.channels), 12345, np.int16)
        ti = SimpleNamespace(currentTime=self.sd.stream_time, outputBufferDacTime=self.sd.stream_time + dac_delay)
        self.callback(out, frames, ti, SimpleNamespace(output_underflow=False))
        return out


class _FakeSD:
    class PortAudioError(Exception):
        pass

    def __init__(self, *, refuse_channels=(), no_devices=False):
        self.refuse_channels = set(refuse_channels)
        self.no_devices = no_devices
        self.streams: list[_FakeStream] = []
        self.stream_time = 50.0

    def OutputStream(self, **kw):  # noqa: N802 - sounddevice's name
        return _FakeStream(self, **kw)

    def query_devices(self, device=None, kind=None):
        if self.no_devices:
            raise self.PortAudioError("Error querying device -1")
        return {"name": "fake out"}


def test_audio_clock_counts_samples_heard():
    sd = _FakeSD()
    out = AudioOutput(AudioConfig(sample_rate=8000), sd=sd)
    stream = sd.streams[0]
    assert stream.started and out.kind == "audio" and out.channels == 1
    # Idle: silence.
    assert (stream.pump(160) == 0).all()
    samples = (np.arange(8000) % 1000).astype(np.int16)  # 1 s
    pb = out.play(samples, 8000)
    assert pb.now() == 0.0 and not pb.done
    buf = stream.pump(800, dac_delay=0.05)  # samples 0..799 reach the DAC at t+0.05
    np.testing.assert_array_equal(buf[:, 0], samples[:800])
    assert pb.now() == 0.0  # nothing heard yet
    sd.stream_time += 0.05 + 0.03
    assert pb.now() == pytest.approx(0.03)  # 240 of the 800 samples heard
    sd.stream_time += 1.0  # no callback for a second (a stall): the clock stops at what was handed over
    assert pb.now() == pytest.approx(0.1)
    sd.stream_time -= 0.5  # stream time is monotonic in reality; the clock must be too
    assert pb.now() == pytest.approx(0.1)


def test_audio_clock_pause_rewinds_unheard_samples():
    sd = _FakeSD()
    out = AudioOutput(AudioConfig(sample_rate=8000), sd=sd)
    stream = sd.streams[0]
    samples = np.arange(8000, dtype=np.int16)
    pb = out.play(samples, 8000)
    stream.pump(800, dac_delay=0.0)
    sd.stream_time += 0.05  # 400 heard, 400 in the device
    pb.pause()
    assert pb.now() == pytest.approx(0.05) and not pb.playing
    assert (stream.pump(800) == 0).all()  # paused: silence
    sd.stream_time += 1.0
    assert pb.now() == pytest.approx(0.05)
    pb.resume()
    buf = stream.pump(800, dac_delay=0.0)
    np.testing.assert_array_equal(buf[:, 0], samples[400:1200])  # the unheard part is played again
    sd.stream_time += 0.01
    assert pb.now() == pytest.approx(0.06)


def test_audio_playback_ends_and_stops():
    sd = _FakeSD()
    out = AudioOutput(AudioConfig(sample_rate=8000), sd=sd)
    stream = sd.streams[0]
    pb = out.play(np.ones(1000, np.int16), 8000)
    buf = stream.pump(1600, dac_delay=0.0)
    assert (buf[:1000, 0] == 1).all() and (buf[1000:] == 0).all()
    assert not pb.done
    sd.stream_time += 0.2
    assert pb.done and pb.now() == pytest.approx(1000 / 8000)
    # A new utterance replaces the old one; stopping freezes its clock.
    pb2 = out.play(np.ones(8000, np.int16), 8000)
    stream.pump(800, dac_delay=0.0)
    sd.stream_time += 0.05
    pb2.stop()
    sd.stream_time += 0.05
    assert pb2.done and pb2.stopped and pb2.now() == pytest.approx(0.05)
    assert (stream.pump(100) == 0).all()
    out.close()
    assert stream.closed


def test_audio_output_resamples_and_falls_back_to_stereo():
    sd = _FakeSD(refuse_channels={1})
    out = AudioOutput(AudioConfig(sample_rate=22050), sd=sd)
    assert out.channels == 2
    pb = out.play(np.ones(11025, np.int16) * 1000, 11025)  # 1 s at half the rate
    assert pb.samples.size == pytest.approx(22050, abs=2) and pb.duration == pytest.approx(1.0, abs=1e-3)
    buf = sd.streams[-1].pump(100)
    assert buf.shape == (100, 2) and (buf[:, 0] == buf[:, 1]).all()
    with pytest.raises(ValueError, match="int16"):
        out.play(np.zeros(10, np.float32), 22050)


# ------------------------------------------------------- no-device fallback


def test_no_device_warns_once_and_uses_the_wall_clock():
    msgs = []
    out = open_output(sd=_FakeSD(no_devices=True), warn=msgs.append)
    assert isinstance(out, WallOutput) and out.kind == "wall"
    assert len(msgs) == 1 and "\n" not in msgs[0]
    assert msgs[0].startswith("facemap: warning: no sound device") and "wall clock" in msgs[0]
    # A device that refuses every stream: the same.
    msgs.clear()
    out = open_output(sd=_FakeSD(refuse_channels={1, 2}), warn=msgs.append)
    assert isinstance(out, WallOutput) and "Invalid number of channels" in msgs[0]
    # --no-sound: no device tried, no warning.
    msgs.clear()
    assert open_output(sound=False, warn=msgs.append).kind == "wall" and msgs == []


def test_no_device_real_portaudio():
    """With PortAudio reaching no device at all: one warning line on stderr, the wall clock."""
    env = dict(os.environ, PULSE_SERVER="unix:/nonexistent/facemap-no-pulse", HOME="/nonexistent")
    r = run_python("""
        import json, sounddevice as sd
        n_out = sum(1 for d in sd.query_devices() if d["max_output_channels"] > 0)
        from facemap.live.audio_out import open_output
        o = open_output()
        pb = o.play(__import__("numpy").zeros(2205, "int16"), 22050)
        print(json.dumps({"kind": o.kind, "n_out": n_out, "duration": pb.duration}))
    """, env)
    if r["n_out"] > 0:
        pytest.skip("this machine has a sound output device, so the no-device path cannot be shown for real")
    assert r["kind"] == "wall" and r["duration"] == pytest.approx(0.1)
    warn = [ln for ln in r["_stderr"].splitlines() if ln.startswith("facemap: warning:")]
    assert len(warn) == 1 and "no sound device" in warn[0]


# ------------------------------------------------------ real audio path


@pytest.mark.realtime
def test_audio_clock_through_pulseaudio_null_sink(pulse_env):
    """The stream plays in real time and the clock follows it: smooth, monotonic, slope 1."""
    r = run_python("""
        import json, time, numpy as np
        from facemap.live.audio_out import open_output, AudioOutput
        o = open_output()
        assert isinstance(o, AudioOutput), o.describe()
        running = o.wait_running(5.0)
        a = (np.sin(np.arange(22050) * 0.05) * 3000).astype(np.int16)   # 1.0 s
        runs = []
        # A run a busy machine starved the device in is played again, up to 4 times: the clock then
        # rightly stops with the sound, so its pace against the wall clock says nothing.
        def paced(run):
            return abs(run["slope"] - 1.0) <= 0.02 and run["resid_p90"] < 0.005
        while len(runs) < 4 and not (runs and paced(runs[-1])):
            u0 = o.underflows
            t0 = time.monotonic()
            pb = o.play(a, 22050)
            xs = []
            while not pb.done and time.monotonic() - t0 < 5:
                xs.append((time.monotonic() - t0, pb.now()))
                time.sleep(0.004)
            xs = np.array(xs)
            on = xs[(xs[:, 1] > 0.05) & (xs[:, 1] < 0.95)]
            slope = np.polyfit(on[:, 0], on[:, 1], 1)[0]
            resid = np.abs(on[:, 1] - np.polyval(np.polyfit(on[:, 0], on[:, 1], 1), on[:, 0]))
            runs.append({"slope": slope, "resid_p90": float(np.percentile(resid, 90)),
                         "resid_max": float(resid.max()),
                         "backwards": int((np.diff(xs[:, 1]) < 0).sum()), "final": float(pb.now()),
                         "start_delay": pb.first_sample_time - t0, "elapsed": xs[-1, 0],
                         "underflows": o.underflows - u0})
        print(json.dumps({"running": running, "runs": runs, "device": o.describe()}))
        o.close()
    """, pulse_env)
    assert r["running"], r
    for run in r["runs"]:
        assert run["backwards"] == 0 and run["final"] == pytest.approx(1.0, abs=1e-3), r
        assert run["slope"] < 1.02, r  # never ahead of the sound
        # Measured: about 50 ms on an idle machine; a loaded one can take longer to get going.
        assert 0 <= run["start_delay"] < 2.0, r
        assert run["elapsed"] >= 1.0 + run["start_delay"] - 0.02, r  # heard whole before it is done
    run = r["runs"][-1]  # the first run that kept pace, or the fourth
    assert run["slope"] == pytest.approx(1.0, abs=0.02), r  # paced in real time (measured: 1.0001)
    # Smooth between callbacks (measured: < 0.1 ms); the max allows for the odd preemption between
    # reading the wall clock and the playback clock on a busy machine.
    assert run["resid_p90"] < 0.005 and run["resid_max"] < 0.1, r
    # (the upper bound leaves a busy machine's polling and scheduling room; never early is the check above)
    assert run["elapsed"] <= 1.0 + run["start_delay"] + 1.0, r


def test_callback_errors_never_escape_and_a_dead_device_ends_playback():
    sd = _FakeSD()
    out = AudioOutput(AudioConfig(sample_rate=8000), sd=sd)
    stream = sd.streams[0]
    pb = out.play(np.ones(8000, np.int16), 8000)
    bad = np.full(50, 7, np.int16)  # shorter than the frames asked for: filling it raises
    ti = SimpleNamespace(currentTime=sd.stream_time, outputBufferDacTime=0.0)
    out._callback(bad, 100, ti, SimpleNamespace(output_underflow=True))
    assert out.callback_errors == 1 and out.underflows == 1 and not bad.any()
    assert not pb.done
    stream.stop()  # the device went away
    assert pb.done
