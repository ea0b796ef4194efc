"""The One Euro filter: an adaptive low-pass that smooths jitter at rest and follows fast motion.

Each channel is an exponential smoother whose cutoff frequency rises with
the signal's (itself smoothed) speed: ``fc = min_cutoff + beta * |dx/dt|``.
At rest the cutoff is ``min_cutoff`` (jitter is averaged over many frames);
in fast motion it is high and the lag small.  The filter is causal, so the
same code serves a recorded driver and a live camera.

References
----------
G. Casiez, N. Roussel and D. Vogel, "1 Euro Filter: A Simple Speed-based
Low-pass Filter for Noisy Input in Interactive Systems", CHI 2012.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OneEuroConfig", "OneEuroFilter", "one_euro"]


@dataclass(frozen=True)
class OneEuroConfig:
    """Parameters of the One Euro filter, for signals in units of their range (0-1 for most controls).

    Attributes
    ----------
    min_cutoff : float
        Cutoff at rest, Hz (> 0).  Lower: smoother at rest, more lag when
        slow motion starts.
    beta : float
        Cutoff increase per unit of speed (range units per second), Hz s (>= 0).
        Higher: less lag in fast motion.
    d_cutoff : float
        Cutoff of the speed estimate, Hz (> 0).
    """

    min_cutoff: float = 1.5
    beta: float = 4.0
    d_cutoff: float = 8.0

    def __post_init__(self) -> None:
        if not float(self.min_cutoff) > 0:
            raise ValueError(f"min_cutoff must be > 0 Hz, got {self.min_cutoff}")
        if not float(self.beta) >= 0:
            raise ValueError(f"beta must be >= 0, got {self.beta}")
        if not float(self.d_cutoff) > 0:
            raise ValueError(f"d_cutoff must be > 0 Hz, got {self.d_cutoff}")


def _alpha(cutoff: np.ndarray | float, rate: float) -> np.ndarray:
    """Smoothing factor of an exponential filter with `cutoff` Hz sampled at `rate` Hz."""
    tau = 1.0 / (2.0 * np.pi * np.asarray(cutoff, dtype=np.float64))
    return 1.0 / (1.0 + tau * rate)


class OneEuroFilter:
    """A causal One Euro filter over C channels at a fixed sample rate.

    Parameters
    ----------
    rate : float
        Samples per second, Hz (the video's fps).
    config : OneEuroConfig, optional
    scale : ndarray of shape (C,) or float, optional
        Each channel's unit: samples are divided by it before filtering (so
        ``beta`` means the same for a control in degrees as for one in 0-1)
        and multiplied back after.

    Examples
    --------
    >>> f = OneEuroFilter(30.0)
    >>> [round(float(f(np.array([1.0]))[0]), 3) for _ in range(3)]
    [1.0, 1.0, 1.0]
    """

    def __init__(self, rate: float, config: OneEuroConfig | None = None, scale=1.0) -> None:
        if not float(rate) > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate}")
        self.rate = float(rate)
        self.config = config or OneEuroConfig()
        self._scale = np.asarray(scale, dtype=np.float64)
        if np.any(self._scale <= 0):
            raise ValueError("scale must be positive")
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the past: the next sample passes unchanged."""
        self._x = self._dx = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Filter one sample.

        Parameters
        ----------
        x : ndarray of shape (C,)

        Returns
        -------
        ndarray of shape (C,), float64
        """
        x = np.asarray(x, dtype=np.float64) / self._scale
        c = self.config
        if self._x is None:
            self._x, self._dx = x.copy(), np.zeros_like(x)
            return x * self._scale
        dx = (x - self._x) * self.rate
        a_d = _alpha(c.d_cutoff, self.rate)
        self._dx = self._dx + a_d * (dx - self._dx)
        cutoff = c.min_cutoff + c.beta * np.abs(self._dx)
        a = _alpha(cutoff, self.rate)
        self._x = self._x + a * (x - self._x)
        return self._x * self._scale


def one_euro(values: np.ndarray, rate: float, config: OneEuroConfig | None = None, scale=1.0) -> np.ndarray:
    """Filter a whole track causally.

    Parameters
    ----------
    values : ndarray of shape (F, C)
    rate : float
        Samples per second, Hz.
    config : OneEuroConfig, optional
    scale : ndarray of shape (C,) or float
        Channel units (see :class:`OneEuroFilter`).

    Returns
    -------
    ndarray of shape (F, C), float64

    References
    ----------
    Casiez, Roussel & Vogel, CHI 2012.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"values must have shape (F, C), got {v.shape}")
    f = OneEuroFilter(rate, config, scale)
    return np.stack([f(row) for row in v]) if len(v) else v.copy()
