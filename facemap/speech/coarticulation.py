"""Coarticulation by dominance blending (Cohen & Massaro 1993).

Every segment s of a viseme timeline pulls each mouth control p towards its
target T_sp with a *dominance* that peaks at the segment and falls off as a
negative exponential in time::

    D_sp(t) = alpha_sp * exp(-theta_sp * d(t) ** c)

where ``d`` is the distance in seconds from the segment (see below), ``theta``
is the anticipatory rate before the segment and the carry-over rate after it,
and the control's value is the dominance-weighted mean of all targets::

    F_p(t) = sum_s D_sp(t) T_sp / sum_s D_sp(t)

This reproduces coarticulation without rules: a consonant with low
dominance takes the shape of its vowels, rounding spreads ahead of a rounded
vowel, and a bilabial with an overwhelming ``lip_close`` dominance still shuts
the lips between two open vowels.

One departure from the paper: ``d`` is measured from a *plateau* around the
segment centre (``plateau`` x the half-duration) instead of from the centre
itself.  With the pure centre form, a long vowel would let its neighbours
take over well inside its own span; the plateau keeps a segment's target
reached across its middle.  ``plateau=0`` gives the original formulation.

References
----------
.. [1] M. M. Cohen and D. W. Massaro, "Modeling coarticulation in synthetic
   visual speech", in *Models and Techniques in Computer Animation*,
   N. M. Thalmann and D. Thalmann, eds., Springer, 1993, pp. 139-156.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from facemap.rig.control import neutral

from .timeline import Timeline
from .track import ControlTrack
from .visemes import MOUTH_INDEX, VISEME_POSES, Viseme, VisemePose, VisemeTimeline, to_visemes

__all__ = ["dominance", "coarticulate", "articulation_track", "DEFAULT_PLATEAU"]

#: Fraction of a segment's half-duration, around its centre, at full dominance.
DEFAULT_PLATEAU = 0.5
# Dominance below this fraction of a segment's alpha is treated as zero, so
# each segment only touches the frames near it (exp(-13.8) = 1e-6).
_CUTOFF = 13.8


def dominance(
    t: np.ndarray,
    start: int,
    end: int,
    pose: VisemePose,
    *,
    plateau: float = DEFAULT_PLATEAU,
    power: float = 1.0,
) -> np.ndarray:
    """Cohen-Massaro dominance of one segment at times ``t``.

    Parameters
    ----------
    t : array_like of shape (F,)
        Times, milliseconds.
    start, end : int
        The segment, milliseconds.
    pose : VisemePose
        Supplies alpha and the before/after rates theta (1/s).
    plateau : float
        Fraction (0-1) of the half-duration around the centre held at alpha.
    power : float
        The exponent c of the paper (1 = plain exponential).

    Returns
    -------
    ndarray of shape (F, 6), float64
        Dominance of each mouth control.
    """
    t = np.asarray(t, dtype=np.float64)
    centre = 0.5 * (start + end)
    half = plateau * 0.5 * (end - start)
    tau = t - centre
    d = np.maximum(np.abs(tau) - half, 0.0)[:, None] / 1000.0
    theta = np.where(tau[:, None] < 0, pose.rate_before[None, :], pose.rate_after[None, :])
    return pose.dominance[None, :] * np.exp(-theta * d**power)


def coarticulate(
    visemes: VisemeTimeline,
    times: np.ndarray,
    *,
    poses: Mapping[Viseme, VisemePose] = VISEME_POSES,
    plateau: float = DEFAULT_PLATEAU,
    power: float = 1.0,
) -> np.ndarray:
    """Blend viseme targets into mouth-control values by dominance.

    Parameters
    ----------
    visemes : VisemeTimeline
    times : array_like of shape (F,)
        Sorted sample times, milliseconds.
    poses : mapping of Viseme to VisemePose
        Targets and dominance parameters; ``VISEME_POSES`` by default.
    plateau, power : float
        See ``dominance``.

    Returns
    -------
    ndarray of shape (F, 6), float32
        Values of ``MOUTH_CONTROLS``.  Times far from every segment get the
        ``REST`` target.

    References
    ----------
    .. [1] Cohen & Massaro (1993), eq. for F_p(t) (weighted target average).
    """
    if not 0.0 <= plateau <= 1.0:
        raise ValueError(f"plateau must be in [0, 1], got {plateau}")
    if power <= 0:
        raise ValueError(f"power must be positive, got {power}")
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"times must have shape (F,), got {t.shape}")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise ValueError("times must be sorted")
    num = np.zeros((t.size, 6))
    den = np.zeros((t.size, 6))
    for seg in visemes:
        pose = poses[seg.value]
        # Only the frames where this segment's dominance is non-negligible.
        reach = 1000.0 * (_CUTOFF / float(min(pose.rate_before.min(), pose.rate_after.min()))) ** (1.0 / power)
        half = plateau * 0.5 * seg.duration
        centre = 0.5 * (seg.start + seg.end)
        j0 = np.searchsorted(t, centre - half - reach, side="left")
        j1 = np.searchsorted(t, centre + half + reach, side="right")
        if j1 <= j0:
            continue
        dom = dominance(t[j0:j1], seg.start, seg.end, pose, plateau=plateau, power=power)
        num[j0:j1] += dom * pose.target[None, :]
        den[j0:j1] += dom
    out = np.empty_like(num)
    have = den > 0
    rest = np.broadcast_to(poses[Viseme.REST].target.astype(np.float64), num.shape)
    np.divide(num, den, out=out, where=have)
    out[~have] = rest[~have]
    return out.astype(np.float32)


def articulation_track(
    timeline: Timeline,
    times: np.ndarray,
    *,
    poses: Mapping[Viseme, VisemePose] = VISEME_POSES,
    plateau: float = DEFAULT_PLATEAU,
) -> ControlTrack:
    """A control track with the mouth driven by ``timeline``, everything else neutral.

    Parameters
    ----------
    timeline : PhonemeTimeline, ShapeTimeline or VisemeTimeline
        Converted with ``to_visemes`` first.
    times : array_like of shape (F,)
        Strictly increasing frame times, integer milliseconds.

    Returns
    -------
    ControlTrack
    """
    vis = to_visemes(timeline)
    times = np.asarray(times)
    mouth = coarticulate(vis, times, poses=poses, plateau=plateau)
    values = np.repeat(neutral()[None, :], times.size, axis=0)
    values[:, MOUTH_INDEX] = mouth
    return ControlTrack(times, values)
