"""ControlTrack: control vectors sampled over time, the output of the speech layer.

The renderer asks ``track.sample(t)`` for the control vector at its own frame
times, so the track's sampling rate and the display rate are independent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from facemap.rig.control import CONTROL_NAMES, clip

__all__ = ["ControlTrack", "frame_times"]


def frame_times(end: int, *, fps: float | None = None, step: int | None = None, start: int = 0) -> np.ndarray:
    """Frame times covering ``[start, end]``, integer milliseconds.

    Parameters
    ----------
    end : int
        Last time to cover, ms; the last frame is at or after it.
    fps : float, optional
        Frames per second; frame k is at ``start + round(k * 1000 / fps)``.
    step : int, optional
        Frame spacing in ms (used when ``fps`` is not given; default 10).
    start : int
        First frame time, ms.

    Returns
    -------
    ndarray of shape (F,), int64
        Strictly increasing, F >= 1.
    """
    if fps is not None and step is not None:
        raise ValueError("give fps or step, not both")
    if end < start:
        raise ValueError(f"end ({end} ms) is before start ({start} ms)")
    if fps is not None:
        if not (np.isfinite(fps) and 0 < fps <= 1000):
            raise ValueError(f"fps must be in (0, 1000], got {fps}")
        n = int(np.ceil((end - start) * fps / 1000.0 - 1e-9)) + 1
        return start + np.round(np.arange(n) * (1000.0 / fps)).astype(np.int64)
    step = 10 if step is None else int(step)
    if step <= 0:
        raise ValueError(f"step must be a positive number of ms, got {step}")
    n = -(-(end - start) // step) + 1
    return start + np.arange(n, dtype=np.int64) * step


@dataclass(frozen=True, eq=False)
class ControlTrack:
    """Control vectors at increasing times, linearly interpolated between them.

    Attributes
    ----------
    times : ndarray of shape (F,), int64
        Strictly increasing sample times, milliseconds.
    values : ndarray of shape (F, C), float32
        Control vector at each time, columns in ``names`` order.
    names : tuple of str
        Column names; ``facemap.rig.control.CONTROL_NAMES`` by default.
    """

    times: np.ndarray
    values: np.ndarray
    names: tuple[str, ...] = field(default=CONTROL_NAMES)

    def __post_init__(self) -> None:
        t = np.asarray(self.times)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"times must have shape (F,) with F >= 1, got {t.shape}")
        if not np.issubdtype(t.dtype, np.integer):
            if not np.all(np.mod(t, 1) == 0):
                raise ValueError("times must be whole milliseconds")
        t = t.astype(np.int64)
        if np.any(np.diff(t) <= 0):
            raise ValueError("times must be strictly increasing")
        names = tuple(str(n) for n in self.names)
        if len(set(names)) != len(names):
            raise ValueError(f"names must be unique, got {names}")
        v = np.array(self.values, dtype=np.float32)
        if v.shape != (t.size, len(names)):
            raise ValueError(f"values must have shape ({t.size}, {len(names)}), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("values contain NaN or infinite numbers")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "names", names)

    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def start(self) -> int:
        return int(self.times[0])

    @property
    def end(self) -> int:
        return int(self.times[-1])

    def column(self, name: str) -> np.ndarray:
        """One control over time, shape (F,) float32 (read-only view)."""
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise ValueError(f"no control {name!r}; track has {', '.join(self.names)}") from None

    def sample(self, t) -> np.ndarray:
        """Control vector(s) at time(s) ``t``, linearly interpolated.

        Parameters
        ----------
        t : float or array_like of shape (N,)
            Milliseconds; outside the track the first/last vector is held.

        Returns
        -------
        ndarray of shape (C,) or (N, C), float32
        """
        ta = np.asarray(t, dtype=np.float64)
        scalar = ta.ndim == 0
        ta = np.atleast_1d(ta)
        times = self.times
        j = np.clip(np.searchsorted(times, ta, side="right") - 1, 0, max(times.size - 2, 0))
        if times.size == 1:
            out = np.repeat(self.values, ta.size, axis=0)
        else:
            t0 = times[j].astype(np.float64)
            t1 = times[j + 1].astype(np.float64)
            w = np.clip((ta - t0) / (t1 - t0), 0.0, 1.0)[:, None]
            out = (1.0 - w) * self.values[j] + w * self.values[j + 1]
        out = out.astype(np.float32)
        return out[0] if scalar else out

    def with_columns(self, **columns: np.ndarray) -> "ControlTrack":
        """A copy with some columns replaced (each shape (F,)), then clipped.

        Clipping only applies when ``names`` are the standard controls.
        """
        v = self.values.copy()
        for name, col in columns.items():
            if name not in self.names:
                raise ValueError(f"no control {name!r}; track has {', '.join(self.names)}")
            c = np.asarray(col, dtype=np.float32)
            if c.shape != (len(self),):
                raise ValueError(f"column {name!r} must have shape ({len(self)},), got {c.shape}")
            v[:, self.names.index(name)] = c
        if self.names == CONTROL_NAMES:
            v = clip(v)
        return ControlTrack(self.times, v, self.names)
