"""The eyes beyond the lids' landmarks: a look-down told from a blink, and the tracker's gaze on a rendered face.

A look-down narrows the eye as a half blink does (the upper lid follows
the iris down), so the eye aspect ratio alone takes it for one.  What
differs is the iris: in a look-down it still shows between the lids, in a
blink it is covered.  :func:`iris_shown` compares the dark area the
tracker measures in each eye (``TrackedFrame.iris``,
:func:`facemap.track.tracker.iris_visible`) with the neutral's; the
retargeting then takes a narrowing through which the iris shows for the lid
following the gaze (no blink) and measures the gaze through it.

:func:`gaze_scale` measures, on the target's own renders, how far the
tracker sees the rig's irises move (the iris model sees a rendered iris
move about a third of what it does), so the retargeted gaze is scaled back.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["BLINK_MAX_MS", "EYES", "IRIS_SHOWN", "LOOK_DOWN", "LookDownHold", "gaze_scale", "iris_shown",
           "iris_visible", "look_down_frames"]

#: iBUG indices of each eye's six points (p1 outer/inner corner, p2 p3 upper lid, p4 corner, p5 p6 lower lid);
#: "l" is the eye on the image's left.
EYES = {"l": np.arange(36, 42), "r": np.arange(42, 48)}

#: The dark area showing in the less open eye over the neutral's: at or below the first the iris is
#: covered (a blink), at or above the second it shows (a look-down), a linear ramp between.
#: Rendered franck_02159 (tracked): blinks 1.0 and 0.8 give 0.17-0.48, a look-down with the lids half
#: down 0.55-0.76, the eyes straight ahead 0.9-1.
IRIS_SHOWN = (0.4, 0.6)

#: A blink closes and opens again within this (ms): a narrowing that covers the iris for longer is
#: the lids following a look-down.  On franck.mp4 (frames 0-300) the one blink narrows the eyes for
#: 6 frames (250 ms, 164-169), the look-down for 49 (2 s, 220-268); the iris is covered in both
#: (Face Mesh's lids stop short, and a look-down's upper lid comes down over the iris), and the
#: head's nod hardly differs (5-8 degrees below the neutral in the look-down, 4-6 in the blink).
#: Blinks last 100-400 ms (Stern et al. 1984; Caffier et al. 2003).
BLINK_MAX_MS = 400.0
#: What a look-down poses: the blinks capped at ``lid`` (the upper lids half down, as the real ones
#: follow the cornea) and ``gaze_y`` at ``gaze`` (the irises low).
LOOK_DOWN = {"lid": 0.5, "gaze": 0.8}
#: A frame's blink (either eye, before the filter) above this is a narrowing.
_NARROW = 0.25


def look_down_frames(blinks: np.ndarray, fps: float, max_ms: float = BLINK_MAX_MS) -> np.ndarray:
    """Frames (F,) bool in a narrowing of the eyes that lasts longer than a blink: a look-down.

    Parameters
    ----------
    blinks : ndarray of shape (F, 2)
        ``blink_l``, ``blink_r`` per frame, unfiltered.
    fps : float
        Frame rate, Hz.
    max_ms : float
        Longest narrowing taken for a blink.

    Examples
    --------
    >>> b = np.zeros((30, 2)); b[2:6] = 1.0; b[10:25] = 0.9
    >>> np.flatnonzero(look_down_frames(b, 24.0)).tolist() == list(range(10, 25))
    True
    """
    narrow = np.asarray(blinks, dtype=np.float64).max(axis=1) > _NARROW
    out = np.zeros(len(narrow), bool)
    longest = max_ms * fps / 1000.0
    edges = np.flatnonzero(np.diff(np.r_[0, narrow.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a > longest:
            out[a:b] = True
    return out


class LookDownHold:
    """:func:`look_down_frames` as it goes, one frame at a time (the live puppet's): a narrowing is
    taken for a look-down once it has lasted longer than a blink can, until it ends."""

    def __init__(self, fps: float, max_ms: float = BLINK_MAX_MS) -> None:
        self._longest = max_ms * fps / 1000.0
        self._run = 0

    def __call__(self, blinks: np.ndarray) -> bool:
        """Whether this frame (``blink_l``, ``blink_r``, unfiltered) is in a look-down."""
        self._run = self._run + 1 if float(np.max(blinks)) > _NARROW else 0
        return self._run > self._longest


def iris_shown(iris: np.ndarray | None, neutral_iris: np.ndarray | None) -> float | None:
    """How far the iris shows in the less open eye: 0 covered (a blink), 1 showing; None if not measured.

    Parameters
    ----------
    iris, neutral_iris : ndarray of shape (2,) or None
        The dark area showing in each eye (image-left, image-right) this
        frame and at the neutral, squared eye widths.

    Returns
    -------
    float in [0, 1], or None
        None when either is missing or the neutral shows no dark area (an
        eye too small to measure).

    Examples
    --------
    >>> iris_shown(np.array([0.05, 0.09]), np.array([0.1, 0.1]))
    0.5
    >>> iris_shown(None, np.array([0.1, 0.1])) is None
    True
    """
    if iris is None or neutral_iris is None:
        return None
    n = np.asarray(neutral_iris, dtype=np.float64)
    if n.shape != (2,) or not np.all(n > 0):
        return None
    vis = float(np.min(np.asarray(iris, dtype=np.float64) / n))
    lo, hi = IRIS_SHOWN
    return float(np.clip((vis - lo) / (hi - lo), 0.0, 1.0))


def iris_visible(image_bgr: np.ndarray, ibug68: np.ndarray) -> np.ndarray:
    """The dark area showing inside each eye: the iris and pupil between the lids.

    Around each eye a box of 1.6 x 1.2 eye widths is taken; the skin's
    brightness is the median of the red channel (skin is brightest in red,
    an iris of any colour dark) outside the eye's six-point polygon, and the
    pixels inside the polygon (stretched 1.4 x across the eye line: Face
    Mesh places the lids inside the real ones, and hardly closes them) darker
    than 0.55 of it are counted.  In a look-down the upper lid follows the
    iris and the eye narrows as in a half blink, but the iris still shows; in
    a blink it is covered and only the lashes' line is left.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
    ibug68 : ndarray of shape (68, 2)
        Landmarks, pixels.

    Returns
    -------
    ndarray of shape (2,)
        Per eye (image-left, image-right): the dark area in squared eye
        widths (about 0.1 for an open eye; compare a frame with the
        neutral's); 0 for an eye too small to measure.
    """
    red = image_bgr[..., 2]
    h, w = red.shape
    p = np.asarray(ibug68, dtype=np.float64)
    out = np.zeros(2)
    for k, side in enumerate(("l", "r")):
        e = p[EYES[side]]
        width = float(np.hypot(*(e[3] - e[0])))
        if width < 6.0:
            continue
        c = e.mean(0)
        x0, y0 = np.floor(c - [0.8 * width, 0.6 * width]).astype(int)
        x1, y1 = np.ceil(c + [0.8 * width, 0.6 * width]).astype(int)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 - x0 < 4 or y1 - y0 < 4:
            continue
        u = (e[3] - e[0]) / width
        v = np.array([-u[1], u[0]])
        q = e - c
        poly = c + np.outer(q @ u, u) + 1.4 * np.outer(q @ v, v)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round(poly - [x0, y0]).astype(np.int32), 1)
        patch = red[y0:y1, x0:x1]
        inside = mask.astype(bool)
        if inside.all() or not inside.any():
            continue
        skin = float(np.median(patch[~inside]))
        out[k] = np.count_nonzero(patch[inside] < 0.55 * skin) / width ** 2
    return out


def gaze_scale(rig, render, tracker, rest_nodes: np.ndarray, retargeter, amount: float = 0.8) -> np.ndarray | None:
    """The tracker's gaze of the target's renders at ``gaze_x`` and ``gaze_y`` = ``amount``, per unit.

    Parameters
    ----------
    rig : facemap.rig.Rig
    render : callable
        ``render(nodes (N, 2)) -> (H, W, 3) uint8 BGR`` (as for ``calibrate``).
    tracker : facemap.track.Tracker
    rest_nodes : ndarray of shape (N, 2)
        The rig at rest.
    retargeter : callable
        ``retargeter(rig, neutral (68, 2), neutral_gaze=(2, 2))`` returns a
        ``facemap.track.Retargeter`` (passed in: that module calls this one).
    amount : float
        The gaze posed, in (0, 1].

    Returns
    -------
    ndarray of shape (2,) or None
        (along, across): the retargeted gaze (before its dead zone) over the
        gaze posed, clipped to [0.1, 2]; None if a render shows no face.
    """
    from ..rig.control import CONTROL_NAMES, N_CONTROLS

    tracker.reset()
    t0 = tracker.step(render(rest_nodes))
    if t0 is None:
        return None
    rt = retargeter(rig, t0.ibug68, neutral_gaze=t0.gaze)
    batch = np.zeros((2, N_CONTROLS), np.float32)
    batch[0, CONTROL_NAMES.index("gaze_x")] = batch[1, CONTROL_NAMES.index("gaze_y")] = amount
    got = []
    for j, p in enumerate(rig.pose_many(batch)):
        tracker.reset()
        t = tracker.step(render(p))
        if t is None:
            return None
        off = (t.gaze - t0.gaze) * rt._eye_w[:, None]  # face units, as Retargeter.solve measures it
        got.append(float(off.mean(0)[j] / rt._gaze_travel[j]) / amount)
    return np.clip(np.array(got), 0.1, 2.0)
