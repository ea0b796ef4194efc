"""Sound out, and the clocks the face is drawn by.

The face is drawn for the instant the **audio clock** reports, as in DECface
(Waters & Levergood 1993): the audio device plays at its own pace, and every
frame asks how much of the utterance has actually been heard and poses the
mouth for that time.  Rendering can drop or repeat frames; the sound never
waits for the picture, and the picture never drifts from the sound.

``AudioOutput`` keeps one PortAudio output stream (``sounddevice``) open for
its whole life, writing silence between utterances, so that starting an
utterance costs no device start-up (which, through PulseAudio, takes most of
a second).  Its callback copies samples to the device and records, for each
buffer, which utterance sample it starts with and at what stream time that
buffer reaches the DAC (``outputBufferDacTime``).  An ``AudioPlayback``'s
``now()`` is then::

    position = first_sample_of_last_buffer + (stream_time_now - dac_time_of_that_buffer) * rate

clamped to the samples handed to the device so far and never decreasing, so
the clock advances smoothly between callbacks and counts only samples played.

Without a sound device (PortAudio errors, no output device) ``open_output``
prints one warning line and returns a ``WallOutput``: the same interface,
clocked by ``time.monotonic`` (or an injected time source), silent.

Every clock implements the ``Clock`` protocol: ``now()`` in seconds,
``pause()``, ``resume()`` and ``playing``.

References
----------
.. [1] K. Waters and T. Levergood, "DECface: an automatic lip-synchronization
   algorithm for synthetic faces", DEC Cambridge Research Lab, CRL 93/4, 1993.
.. [2] PortAudio, ``PaStreamCallbackTimeInfo`` and ``Pa_GetStreamTime``,
   http://www.portaudio.com/docs/v19-doxydocs/portaudio_8h.html
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import FacemapError
from .clocks import _check_rate, TimeSource, WallOutput

__all__ = [
    "AudioConfig",
    "AudioUnavailable",
    "AudioOutput",
    "AudioPlayback",
    "open_output",
]


class AudioUnavailable(FacemapError):
    """No sound device can be opened; the message says what PortAudio reported."""


# -------------------------------------------------------------------- audio


@dataclass(frozen=True)
class AudioConfig:
    """How the output stream is opened.

    Attributes
    ----------
    sample_rate : int
        Stream rate, Hz; utterances at other rates are resampled to it.
        espeak-ng speaks at 22050 Hz, so that is the default.
    device : int or str or None
        PortAudio output device (index or name substring); None = default.
    latency : float or {"low", "high"}
        Suggested output latency, seconds.  30 ms is short enough not to be
        noticed (the clock accounts for it anyway) and long enough that a busy
        render loop holding the GIL does not starve the callback.
    blocksize : int
        Frames per callback; 0 lets PortAudio choose (best for latency).
    """

    sample_rate: int = 22050
    device: int | str | None = None
    latency: float | str = 0.03
    blocksize: int = 0

    def __post_init__(self) -> None:
        _check_rate(self.sample_rate)
        if isinstance(self.latency, str):
            if self.latency not in ("low", "high"):
                raise ValueError(f"latency must be seconds or 'low'/'high', got {self.latency!r}")
        elif isinstance(self.latency, bool) or not (np.isfinite(self.latency) and 0 <= self.latency <= 2):
            raise ValueError(f"latency must be 0-2 seconds, got {self.latency!r}")
        if isinstance(self.blocksize, bool) or int(self.blocksize) != self.blocksize or not 0 <= self.blocksize <= 65536:
            raise ValueError(f"blocksize must be 0-65536 frames, got {self.blocksize!r}")


class AudioPlayback:
    """One utterance on an ``AudioOutput``; its clock counts samples heard.

    Created by ``AudioOutput.play``; every method may be called from any
    thread.  Positions are in samples at the stream rate.
    """

    kind = "audio"

    def __init__(self, out: "AudioOutput", samples: np.ndarray) -> None:
        self._out = out
        self.samples = samples  # int16 (S,), stream rate
        self.rate = out.sample_rate
        self.duration = samples.size / float(self.rate)
        self._lock = threading.Lock()
        self._pos = 0  # next sample to hand to the device
        # (first sample of the last buffer, its DAC time, samples in it): the clock's anchor.
        self._anchor: tuple[int, float, int] | None = None
        self._floor = 0.0  # the clock never reports less than this (samples)
        self._paused = False
        self._stopped = False
        self.first_handed: float | None = None  # time.monotonic() when sample 0 went to the device
        self.first_sample_time: float | None = None  # time.monotonic() when sample 0 reaches the DAC

    # called by AudioOutput's callback, on PortAudio's thread
    def _fill(self, buf: np.ndarray, frames: int, dac_time: float, mono_now: float, stream_now: float) -> None:
        with self._lock:
            if self._paused or self._stopped or self._pos >= self.samples.size:
                buf.fill(0)
                return
            n = min(frames, self.samples.size - self._pos)
            chunk = self.samples[self._pos:self._pos + n]
            buf[:n] = chunk[:, None] if buf.ndim == 2 else chunk
            buf[n:] = 0
            if self._pos == 0:
                self.first_handed = mono_now
                self.first_sample_time = mono_now + max(0.0, dac_time - stream_now)
            self._anchor = (self._pos, dac_time, n)
            self._pos += n

    def _position(self) -> float:
        """Samples heard so far (float), without the lock."""
        if self._anchor is None:
            return self._floor
        p0, dac, n = self._anchor
        if self._paused or self._stopped:
            return self._floor
        t = self._out._stream_time()
        if t is None:  # the output was closed
            return self._floor
        pos = p0 + (t - dac) * self.rate
        pos = min(max(pos, self._floor), float(p0 + n))
        self._floor = pos
        return pos

    def now(self) -> float:
        with self._lock:
            return self._position() / self.rate

    def pause(self) -> None:
        with self._lock:
            if not self._paused and not self._stopped:
                self._floor = self._position()
                self._paused = True

    def resume(self) -> None:
        with self._lock:
            if self._paused and not self._stopped:
                # Samples handed over but not heard before the pause are lost
                # in the device; hand them over again so sound and clock agree.
                self._pos = min(int(round(self._floor)), self.samples.size)
                self._anchor = None
                self._paused = False

    @property
    def playing(self) -> bool:
        return not (self._paused or self._stopped or self.done)

    @property
    def done(self) -> bool:
        if self._stopped:
            return True
        if not self._out.active:  # the device went away: nothing more will be heard
            return True
        with self._lock:
            return self._position() >= self.samples.size

    @property
    def stopped(self) -> bool:
        return self._stopped

    def stop(self) -> None:
        with self._lock:
            if not self._stopped:
                self._floor = self._position()
                self._stopped = True

    def restart(self) -> None:
        with self._lock:
            self._pos = 0
            self._anchor = None
            self._floor = 0.0
            self._paused = self._stopped = False
            self.first_handed = self.first_sample_time = None
        self._out._make_current(self)


class AudioOutput:
    """A persistent PortAudio output stream that plays one utterance at a time.

    Parameters
    ----------
    config : AudioConfig, optional
    sd : module, optional
        The ``sounddevice`` module (injected in tests).

    Raises
    ------
    AudioUnavailable
        If PortAudio cannot be loaded or no output stream can be opened.
    """

    kind = "audio"

    def __init__(self, config: AudioConfig | None = None, *, sd=None) -> None:
        self.config = cfg = config or AudioConfig()
        try:
            if sd is None:
                import sounddevice as sd
        except ModuleNotFoundError:
            raise AudioUnavailable("sounddevice is not installed: pip install 'facemap[live]'") from None
        except (OSError, ImportError) as e:  # sounddevice raises OSError when libportaudio is missing
            raise AudioUnavailable(f"PortAudio is not available ({e})") from None
        self._sd = sd
        self.sample_rate = int(cfg.sample_rate)
        self._current: AudioPlayback | None = None
        self._lock = threading.Lock()
        self.underflows = 0
        self.callback_errors = 0
        self.last_error: Exception | None = None
        self.last_underflow: float | None = None  # time.monotonic() of the latest
        self.frames_out = 0  # every frame handed to the device, silence included
        self._stream = None
        if cfg.device is None:
            try:
                sd.query_devices(kind="output")
            except Exception:  # noqa: BLE001 - PortAudioError or ValueError, by version
                raise AudioUnavailable("PortAudio finds no sound output device") from None
        err: Exception | None = None
        # Mono first; some devices (raw hw: ALSA) only take stereo.
        for channels in (1, 2):
            try:
                stream = sd.OutputStream(samplerate=self.sample_rate, channels=channels, dtype="int16",
                                         device=cfg.device, latency=cfg.latency, blocksize=cfg.blocksize,
                                         callback=self._callback)
                stream.start()
            except Exception as e:  # noqa: BLE001 - PortAudioError, ValueError (no such device) ...
                err = e
                continue
            self._stream = stream
            self.channels = channels
            break
        if self._stream is None:
            raise AudioUnavailable(f"cannot open a sound output ({_one_line(err)})")
        self.latency = float(self._stream.latency)
        try:
            self.device_name = str(sd.query_devices(self._stream.device)["name"])
        except Exception:  # noqa: BLE001 - only used in messages
            self.device_name = str(self._stream.device)

    def _callback(self, outdata, frames, time_info, status) -> None:
        # PortAudio's thread.  An exception here would abort the stream and freeze
        # every clock on it, so nothing may escape: count it and play silence.
        try:
            if status.output_underflow:
                self.underflows += 1
                self.last_underflow = time.monotonic()
            self.frames_out += frames
            pb = self._current
            if pb is None:
                outdata.fill(0)
                return
            stream_now = float(time_info.currentTime)
            dac = float(time_info.outputBufferDacTime)
            if dac <= 0.0:  # host API does not know: assume the reported latency
                dac = stream_now + self.latency
            pb._fill(outdata, frames, dac, time.monotonic(), stream_now)
        except Exception as e:  # noqa: BLE001
            self.callback_errors += 1
            self.last_error = e
            outdata.fill(0)

    @property
    def active(self) -> bool:
        """The stream is open and running (False once closed, or if the device went away)."""
        s = self._stream
        try:
            return s is not None and bool(s.active)
        except Exception:  # noqa: BLE001 - a dead device
            return False

    def _stream_time(self) -> float | None:
        s = self._stream
        return None if s is None else float(s.time)

    def wait_running(self, timeout: float = 3.0) -> bool:
        """Wait until the device consumes samples at its real rate.

        A freshly started stream may sit still for a while (PulseAudio takes
        0.5-1.5 s to start a sink); waiting here once, at start-up, keeps that
        out of the first utterance's latency.  Returns False on timeout.
        """
        window = 0.1
        good = 0
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            f0, t0 = self.frames_out, time.monotonic()
            time.sleep(window)
            rate = (self.frames_out - f0) / max(time.monotonic() - t0, 1e-6)
            good = good + 1 if rate >= 0.6 * self.sample_rate else 0
            if good >= 3:  # steady for 0.3 s, not one burst of buffer filling
                return True
        return False

    def _make_current(self, pb: AudioPlayback) -> None:
        with self._lock:
            old = self._current
            self._current = pb
        if old is not None and old is not pb:
            old.stop()

    def play(self, samples: np.ndarray, sample_rate: int) -> AudioPlayback:
        """Start ``samples`` now (replacing what is playing).

        Parameters
        ----------
        samples : ndarray of shape (S,), int16
        sample_rate : int
            Their rate, Hz; resampled to the stream's when different.

        Returns
        -------
        AudioPlayback
        """
        if self._stream is None:
            raise AudioUnavailable("the sound output is closed")
        _check_rate(sample_rate)
        a = np.asarray(samples)
        if a.ndim != 1 or a.dtype != np.int16:
            raise ValueError(f"samples must be int16 of shape (S,), got {a.dtype} {a.shape}")
        if int(sample_rate) != self.sample_rate:
            from ..speech.audio import resample

            a = resample(a, int(sample_rate), self.sample_rate)
        pb = AudioPlayback(self, np.ascontiguousarray(a))
        self._make_current(pb)
        return pb

    def describe(self) -> str:
        return f"{self.device_name} at {self.sample_rate} Hz, latency {self.latency * 1000:.0f} ms"

    def close(self) -> None:
        """Stop and close the stream (idempotent)."""
        cur = self._current
        if cur is not None:
            cur.stop()
        s, self._stream = self._stream, None
        if s is not None:
            try:
                s.stop()
                s.close()
            except Exception:  # noqa: BLE001 - closing a dead device must not crash shutdown
                pass

    def __enter__(self) -> "AudioOutput":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _one_line(e: BaseException | None) -> str:
    if e is None:
        return "unknown error"
    return " ".join(str(e).split()) or type(e).__name__


def open_output(config: AudioConfig | None = None, *, sound: bool = True, time_source: TimeSource = time.monotonic,
                warn: Callable[[str], None] | None = None, sd=None) -> AudioOutput | WallOutput:
    """The sound device if there is one, else the wall clock with a one-line warning.

    Parameters
    ----------
    config : AudioConfig, optional
    sound : bool
        False: use the wall clock without trying the device (``--no-sound``).
    time_source : callable returning float
        For the wall-clock fallback.
    warn : callable taking str, optional
        Where the warning goes; ``stderr`` by default.
    sd : module, optional
        ``sounddevice`` (injected in tests).

    Returns
    -------
    AudioOutput or WallOutput
    """
    cfg = config or AudioConfig()
    if not sound:
        return WallOutput(cfg.sample_rate, time_source=time_source, reason="sound turned off")
    try:
        return AudioOutput(cfg, sd=sd)
    except AudioUnavailable as e:
        msg = f"facemap: warning: no sound device ({e}); the face is timed by the wall clock, silently"
        (warn or (lambda m: print(m, file=sys.stderr, flush=True)))(msg)
        return WallOutput(cfg.sample_rate, time_source=time_source, reason=str(e))
