"""Clocks and silent outputs: what a player's mouth follows (a playback's position), on the wall clock or by hand."""

from __future__ import annotations

import threading
import time
from typing import Callable, Protocol, runtime_checkable

import numpy as np



TimeSource = Callable[[], float]


@runtime_checkable
class Clock(Protocol):
    """A pausable clock in seconds."""

    def now(self) -> float:
        """Seconds since the clock's zero (frozen while paused)."""

    def pause(self) -> None:
        """Stop the clock (and the sound it stands for)."""

    def resume(self) -> None:
        """Continue from where ``pause`` stopped it."""

    @property
    def playing(self) -> bool:
        """True unless paused (or, for a playback, finished or stopped)."""


class WallClock:
    """Seconds elapsed on a monotonic time source, pausable.

    Parameters
    ----------
    time_source : callable returning float, optional
        Seconds, monotonic; ``time.monotonic`` by default (injected in tests).
    start : bool
        Start running at once (else paused at 0 until ``resume``).
    """

    def __init__(self, time_source: TimeSource = time.monotonic, *, start: bool = True) -> None:
        self._src = time_source
        self._lock = threading.Lock()
        self._elapsed = 0.0  # seconds accumulated before the current run
        self._since: float | None = self._src() if start else None

    def now(self) -> float:
        with self._lock:
            if self._since is None:
                return self._elapsed
            return self._elapsed + max(0.0, self._src() - self._since)

    def pause(self) -> None:
        with self._lock:
            if self._since is not None:
                self._elapsed += max(0.0, self._src() - self._since)
                self._since = None

    def resume(self) -> None:
        with self._lock:
            if self._since is None:
                self._since = self._src()

    def restart(self) -> None:
        """Back to 0, running."""
        with self._lock:
            self._elapsed = 0.0
            self._since = self._src()

    @property
    def playing(self) -> bool:
        return self._since is not None


class ManualClock:
    """A time source that only moves when told to: ``clock()`` returns its seconds.

    For tests and benchmarks that run a session faster than real time; pass
    it wherever a ``time_source`` is taken.
    """

    def __init__(self, t: float = 0.0) -> None:
        self.t = float(t)

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        """Move on by ``dt`` seconds (>= 0); returns the new time."""
        if dt < 0:
            raise ValueError(f"a clock cannot go back (dt={dt})")
        self.t += float(dt)
        return self.t


class Playback(Clock, Protocol):
    """One utterance being played: a ``Clock`` over its audio, plus its end."""

    duration: float

    @property
    def done(self) -> bool:
        """All samples heard (or stopped)."""

    @property
    def stopped(self) -> bool:
        """Cut short by ``stop``."""

    def stop(self) -> None:
        """End now; ``now()`` stays where it was."""

    def restart(self) -> None:
        """Play again from the first sample."""


class Output(Protocol):
    """Where utterances are played: a sound device, or the wall clock."""

    kind: str  # "audio" or "wall"
    sample_rate: int

    def play(self, samples: np.ndarray, sample_rate: int) -> Playback:
        """Start ``samples`` (int16, (S,)) now, replacing whatever was playing."""

    def close(self) -> None:
        """Release the device."""


# --------------------------------------------------------------------- wall


class WallPlayback:
    """An utterance clocked by a ``WallClock``: silent, exact, pausable.

    Parameters
    ----------
    duration : float
        Seconds of audio the utterance has.
    time_source : callable returning float
        Monotonic seconds.
    """

    kind = "wall"

    def __init__(self, duration: float, time_source: TimeSource = time.monotonic) -> None:
        if not np.isfinite(duration) or duration < 0:
            raise ValueError(f"duration must be a finite number of seconds >= 0, got {duration}")
        self.duration = float(duration)
        self._src = time_source
        self._clock = WallClock(time_source)
        self._stopped_at: float | None = None
        self.started_at = time_source()  # time-source seconds at which sample 0 is "heard"

    def now(self) -> float:
        if self._stopped_at is not None:
            return self._stopped_at
        return min(self._clock.now(), self.duration)

    def pause(self) -> None:
        self._clock.pause()

    def resume(self) -> None:
        if self._stopped_at is None:
            self._clock.resume()

    @property
    def playing(self) -> bool:
        return self._clock.playing and not self.done

    @property
    def done(self) -> bool:
        return self._stopped_at is not None or self._clock.now() >= self.duration

    @property
    def stopped(self) -> bool:
        return self._stopped_at is not None

    @property
    def first_sample_time(self) -> float | None:
        """Time-source seconds at which the first sample was (notionally) heard."""
        return self.started_at

    def stop(self) -> None:
        if self._stopped_at is None:
            self._stopped_at = self.now()
            self._clock.pause()

    def restart(self) -> None:
        self._stopped_at = None
        self._clock.restart()
        self.started_at = self._src()


class WallOutput:
    """The no-device stand-in for ``AudioOutput``: playbacks on the wall clock.

    Parameters
    ----------
    sample_rate : int
        Nominal rate (only reported; nothing is played).
    time_source : callable returning float, optional
        Monotonic seconds; inject a ``ManualClock`` to run faster than real time.
    reason : str
        Why there is no sound (shown by ``describe``).
    """

    kind = "wall"

    def __init__(self, sample_rate: int = 22050, *, time_source: TimeSource = time.monotonic,
                 reason: str = "no sound output requested") -> None:
        self.sample_rate = int(sample_rate)
        self.time_source = time_source
        self.reason = reason
        self.latency = 0.0

    def play(self, samples: np.ndarray, sample_rate: int) -> WallPlayback:
        n = int(np.asarray(samples).reshape(-1).size)
        _check_rate(sample_rate)
        return WallPlayback(n / float(sample_rate), self.time_source)

    def describe(self) -> str:
        return f"wall clock (silent: {self.reason})"

    def close(self) -> None:
        pass

    def __enter__(self) -> "WallOutput":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_rate(rate) -> None:
    if isinstance(rate, bool) or int(rate) != rate or not 1000 <= int(rate) <= 384000:
        raise ValueError(f"sample rate must be an integer 1000-384000 Hz, got {rate!r}")
