"""Track a face through a video: 68 landmarks, head pose, eyelids and gaze per frame.

The first frame (and any frame after the face was lost) runs BlazeFace and
Face Mesh as :func:`facemap.mapping.detect_mesh.detect_mesh` does, but on the
whole-image pass only (a driver video is a face that fills the frame).  Every
following frame runs only Face Mesh, on the crop derived from the previous
frame's mesh (MediaPipe's tracking loop: the landmarks of frame ``i`` give
the region of interest of frame ``i + 1``); when the mesh's face-presence
score drops below 0.5 the face is detected again.

Per frame the tracker derives:

* the head pose, as a similarity of the eye corners: ``roll`` is the eye
  line's angle (degrees, positive clockwise on screen, since y is down),
  ``scale`` the outer-eye-corner distance (pixels), ``centre`` their midpoint;
* eyelid openness: the eye aspect ratio of each eye's six iBUG points
  (Soukupova & Cech 2016), ``(|p2 - p6| + |p3 - p5|) / (2 |p1 - p4|)``;
* gaze: the iris centre of MediaPipe's iris model
  (:func:`facemap.mapping.iris.find_irises`, one pass on the crop the
  landmarks place), as its offset from the midpoint of the eye's corners, in
  units of the eye's width along the eye line and perpendicular to it; where
  the iris model is not installed, the darkest blob inside each eye's contour
  stands in (:func:`eye_gaze`).

Coordinates follow :mod:`facemap.types`: image pixels, x right, y down.

References
----------
Kartynnik et al. 2019, "Real-time Facial Surface Geometry from Monocular
Video on Mobile GPUs", arXiv:1907.06724 (the tracking loop).
Soukupova & Cech 2016, "Real-Time Eye Blink Detection using Facial
Landmarks", CVWW 2016 (eye aspect ratio).
Ablavatski et al. 2020, "Real-time Pupil Tracking from Monocular Video for
Digital Puppetry", arXiv:2006.11341 (the iris model).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..errors import FacemapError
from ..mapping import detect_mesh as _dm
from ..mapping.detect_mesh import blazeface as _bf
from ..mapping.detect_mesh import facemesh as _fm
from ..mapping.mesh_ibug import ibug68_from_mesh
from .eyes import EYES, iris_visible
from .headpose import STABLE_MESH

__all__ = ["DriverError", "TrackedFrame", "Tracker", "TrackerConfig", "eye_aspect_ratio", "eye_gaze", "iris_visible"]



class DriverError(FacemapError):
    """A driver video cannot be read, or shows no face where one is needed."""


@dataclass(frozen=True)
class TrackerConfig:
    """How the tracker follows a face.

    Attributes
    ----------
    min_presence : float
        Face Mesh face-presence probability in (0, 1) below which the face is
        taken as lost and detected again (0.5, MediaPipe's).
    gaze : bool
        Estimate gaze from the iris model (two 64 x 64 nets a frame), or the
        darkest blob inside each eye where the model is missing; False
        leaves it at 0.
    """

    min_presence: float = 0.5
    gaze: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < float(self.min_presence) < 1.0:
            raise ValueError(f"min_presence must be in (0, 1), got {self.min_presence}")


@dataclass(frozen=True, eq=False)
class TrackedFrame:
    """What the tracker saw in one frame.

    Attributes
    ----------
    ibug68 : ndarray of shape (68, 2), float32
        iBUG 300-W landmarks, image pixels.
    points : ndarray of shape (468, 2), float32
        The Face Mesh vertices, image pixels.
    score : float
        Face-presence probability of the mesh crop, [0, 1].
    detected : bool
        True if this frame ran the detector (first frame, or the face was lost).
    roll : float
        Eye-line angle, degrees; positive turns clockwise on screen.
    scale : float
        Outer-eye-corner distance, pixels.
    centre : ndarray of shape (2,)
        Midpoint of the outer eye corners, pixels.
    ear : ndarray of shape (2,)
        Eye aspect ratio of the image-left and image-right eye (about 0.3
        open, below 0.15 closed).
    gaze : ndarray of shape (2, 2)
        Per eye (image-left, image-right), the iris centre's offset from the
        midpoint of the eye's corners (or the dark blob's from the contour's
        centre): (along the eye line, perpendicular towards the chin), in eye
        widths; zeros when gaze is off.
    iris : ndarray of shape (2,)
        Per eye, the dark (iris and pupil) area showing between the lids,
        in squared eye widths (:func:`iris_visible`): what tells a look-down
        (the lids narrow, the iris shows) from a blink (the iris is covered).
    mesh3d : ndarray of shape (K, 3), optional
        The ``facemap.track.headpose.STABLE_MESH`` vertices with Face Mesh's
        depth, (x, y, z) pixels (z away from the camera): the head's turn.
    """

    ibug68: np.ndarray
    points: np.ndarray
    score: float
    detected: bool
    roll: float
    scale: float
    centre: np.ndarray
    ear: np.ndarray
    gaze: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    iris: np.ndarray = field(default_factory=lambda: np.zeros(2))
    mesh3d: np.ndarray | None = None


def eye_aspect_ratio(ibug68: np.ndarray) -> np.ndarray:
    """Eye aspect ratio of both eyes.

    Parameters
    ----------
    ibug68 : ndarray of shape (..., 68, 2)
        Landmarks, pixels.

    Returns
    -------
    ndarray of shape (..., 2)
        ``(|p2 - p6| + |p3 - p5|) / (2 |p1 - p4|)`` for the image-left and
        image-right eye; dimensionless.

    References
    ----------
    Soukupova & Cech 2016, "Real-Time Eye Blink Detection using Facial Landmarks".
    """
    p = np.asarray(ibug68, dtype=np.float64)
    out = []
    for side in ("l", "r"):
        e = p[..., EYES[side], :]
        n = np.linalg.norm
        v = n(e[..., 1, :] - e[..., 5, :], axis=-1) + n(e[..., 2, :] - e[..., 4, :], axis=-1)
        h = n(e[..., 0, :] - e[..., 3, :], axis=-1)
        out.append(v / np.maximum(2.0 * h, 1e-9))
    return np.stack(out, axis=-1)


def eye_gaze(gray: np.ndarray, ibug68: np.ndarray) -> np.ndarray:
    """Offset of the darkest blob inside each eye contour from the contour's centre.

    Inside the polygon of the eye's six landmarks, the pixels darker than
    the polygon's 30th brightness percentile are taken as the iris; their
    darkness-weighted centroid, relative to the polygon's mean point, is
    expressed along the eye line and perpendicular to it, in eye widths.

    Parameters
    ----------
    gray : ndarray of shape (H, W), uint8
    ibug68 : ndarray of shape (68, 2)
        Landmarks, pixels.

    Returns
    -------
    ndarray of shape (2, 2)
        Per eye (image-left, image-right): (along, across) offset in eye
        widths; 0 for an eye too small or too closed to measure.
    """
    out = np.zeros((2, 2))
    h, w = gray.shape
    for k, side in enumerate(("l", "r")):
        e = np.asarray(ibug68, dtype=np.float64)[EYES[side]]
        u = e[3] - e[0]
        width = float(np.hypot(*u))
        if width < 6.0:
            continue
        u = u / width * (1 if u[0] >= 0 else -1)
        v = np.array([-u[1], u[0]])
        x0, y0 = np.floor(e.min(0)).astype(int)
        x1, y1 = np.ceil(e.max(0)).astype(int) + 1
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 - x0 < 4 or y1 - y0 < 2:
            continue
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round(e - [x0, y0]).astype(np.int32), 1)
        patch = cv2.GaussianBlur(gray[y0:y1, x0:x1], (3, 3), 0).astype(np.float64)
        inside = mask.astype(bool)
        if inside.sum() < 6:
            continue
        vals = patch[inside]
        thr = np.percentile(vals, 30)
        wgt = np.where(inside, np.clip(thr - patch, 0, None), 0.0)
        if wgt.sum() <= 0:
            continue
        ys, xs = np.mgrid[y0:y1, x0:x1]
        c = np.array([(wgt * (xs + 0.5)).sum(), (wgt * (ys + 0.5)).sum()]) / wgt.sum()
        d = c - e.mean(0)
        out[k] = [d @ u / width, d @ v / width]
    return out


def iris_gaze(image_bgr: np.ndarray, ibug68: np.ndarray) -> np.ndarray | None:
    """Offset of each iris centre from the midpoint of its eye's corners, by MediaPipe's iris model.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
    ibug68 : ndarray of shape (68, 2)
        Landmarks, pixels (the eye corners place the model's crops).

    Returns
    -------
    ndarray of shape (2, 2) or None
        Per eye (image-left, image-right): (along the eye line, across it
        towards the chin), in eye widths; None if the iris model is not
        installed.

    References
    ----------
    Ablavatski et al. 2020, arXiv:2006.11341.
    """
    from ..mapping import iris as _ir
    from ..mapping.models import ModelsMissing

    p = np.asarray(ibug68, dtype=np.float64)
    # both eyes' crops in one forward pass of the net (a batch of 2): what find_irises(refine=0)
    # computes of the iris centres, at about 0.8 of the time of two passes, and without the
    # lids' measurements a tracker does not use
    ms, crops = [], []
    for k, (i, j) in enumerate(_ir._CORNERS):
        if np.hypot(*(p[j] - p[i])) < 1.0:
            return np.zeros((2, 2))
        m = _ir._to_crop(p[i], p[j], flip=k == 1)
        ms.append(m)
        crops.append(cv2.warpAffine(image_bgr, _ir._corner_to_cv(m), (_ir._SIZE, _ir._SIZE),
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    blob = (np.stack(crops)[..., ::-1].astype(np.float32) / 255.0).transpose(0, 3, 1, 2)
    try:
        net = _ir._net()
    except ModelsMissing:
        return None
    with _ir._NET_LOCK:
        net.setInput(np.ascontiguousarray(blob))
        outs = net.forward(net.getUnconnectedOutLayersNames())
    iris = next(o for o in outs if o.size == 2 * _ir._N_IRIS * 3).reshape(2, _ir._N_IRIS, 3)[:, 0, :2]
    out = np.zeros((2, 2))
    for k, (a, b) in enumerate(_ir._CORNERS):
        inv = cv2.invertAffineTransform(ms[k])
        centre = iris[k].astype(np.float64) @ inv[:, :2].T + inv[:, 2]
        u = p[b] - p[a]
        width = float(np.hypot(*u))
        u = u / width * (1 if u[0] >= 0 else -1)
        v = np.array([-u[1], u[0]])
        d = centre - 0.5 * (p[a] + p[b])
        out[k] = [d @ u / width, d @ v / width]
    return out


def _iris_gaze_once(image_bgr: np.ndarray, ibug68: np.ndarray) -> np.ndarray | None:
    """:func:`iris_gaze` by :func:`facemap.mapping.iris.find_irises` (one pass per eye): the reference."""
    from ..mapping.iris import find_irises
    from ..mapping.models import ModelsMissing

    try:
        ir = find_irises(image_bgr, np.asarray(ibug68, dtype=np.float64), refine=0)
    except ModelsMissing:
        return None
    p = np.asarray(ibug68, dtype=np.float64)
    out = np.zeros((2, 2))
    for k, (a, b) in enumerate(((36, 39), (42, 45))):
        u = p[b] - p[a]
        width = float(np.hypot(*u))
        if width < 1e-6:
            continue
        u = u / width * (1 if u[0] >= 0 else -1)
        v = np.array([-u[1], u[0]])
        d = ir.eyes[k].centre - 0.5 * (p[a] + p[b])
        out[k] = [d @ u / width, d @ v / width]
    return out


class Tracker:
    """Follows the largest face through consecutive frames (see the module's notes).

    Parameters
    ----------
    config : TrackerConfig, optional

    Examples
    --------
    >>> tr = Tracker()                                    # doctest: +SKIP
    >>> f = tr.step(frame_bgr)  # TrackedFrame, or None if no face is seen  # doctest: +SKIP
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._last: np.ndarray | None = None  # (468, 2) mesh of the previous frame, or None when lost
        self._iris = True  # the iris model, until it turns out to be missing

    def reset(self) -> None:
        """Forget the face: the next frame is detected afresh."""
        self._last = None

    def _detect(self, image: np.ndarray):
        faces = _dm.detect_faces(image)
        if not faces:
            return None
        # the largest of the first few detections the mesh net confirms (a driver's face is upright:
        # detect_mesh's search of turned copies is not needed)
        hit = None
        for face in faces[:3]:
            xy, z, score = _fm._mesh_once(image, _fm._roi_from_detection(face))
            if score >= self.config.min_presence:
                hit = xy, z, score
                break
        if hit is None:
            return None
        xy, z, score = hit
        xy2, z2, score2 = _fm._mesh_once(image, _fm._roi_from_mesh(xy))
        return (xy2, z2, score2) if score2 >= self.config.min_presence else (xy, z, score)

    def step(self, frame_bgr: np.ndarray, *, gaze: bool | None = None) -> TrackedFrame | None:
        """Track one frame.

        Parameters
        ----------
        frame_bgr : ndarray of shape (H, W, 3), uint8
            The frame, OpenCV BGR order.
        gaze : bool, optional
            Measure the gaze (default: ``config.gaze``); False leaves it at 0
            for :meth:`with_gaze` to add, e.g. on another thread while this
            one tracks the next frame (the next frame's crop needs only the
            landmarks).

        Returns
        -------
        TrackedFrame or None
            None when no face is found (the next frame detects again).
        """
        image = _bf._check_image(frame_bgr)
        detected = False
        res = None
        if self._last is not None:
            xy, z, score = _fm._mesh_once(image, _fm._roi_from_mesh(self._last))
            if score >= self.config.min_presence:
                res = (xy, z, score)
        if res is None:
            detected = True
            res = self._detect(image)
            if res is None:
                self._last = None
                return None
        xy, z, score = res
        self._last = xy
        pts = xy.astype(np.float32)
        lm = ibug68_from_mesh(pts)
        a, b = lm[36].astype(np.float64), lm[45].astype(np.float64)
        d = b - a
        g = self._gaze(image, lm) if (self.config.gaze if gaze is None else gaze) else np.zeros((2, 2))
        return TrackedFrame(ibug68=lm, points=pts, score=float(score), detected=detected,
                            roll=float(np.degrees(np.arctan2(d[1], d[0]))), scale=float(np.hypot(*d)),
                            centre=0.5 * (a + b), ear=eye_aspect_ratio(lm), gaze=g,
                            iris=iris_visible(image, lm), mesh3d=np.c_[xy[STABLE_MESH], z[STABLE_MESH]])

    def _gaze(self, image: np.ndarray, lm: np.ndarray) -> np.ndarray:
        g = iris_gaze(image, lm) if self._iris else None
        if g is None:
            self._iris = False
            gray = image[..., 1]  # green: the iris darkest against the sclera
            g = eye_gaze(np.ascontiguousarray(gray), lm)
        return g

    def with_gaze(self, frame_bgr: np.ndarray, t: TrackedFrame | None) -> TrackedFrame | None:
        """``t`` (a frame tracked with ``gaze=False``) with the gaze of ``frame_bgr`` measured."""
        if t is None or not self.config.gaze:
            return t
        return replace(t, gaze=self._gaze(_bf._check_image(frame_bgr), t.ibug68))


def read_video_frames(path, *, max_frames: int | None = None):
    """Yield the BGR frames of a video file with OpenCV.

    Raises
    ------
    DriverError
        The file is missing, or OpenCV cannot decode a single frame of it.
    """
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise DriverError(f"{path}: no such driver video")
    cap = cv2.VideoCapture(str(p))
    try:
        if not cap.isOpened():
            raise DriverError(f"{path}: cannot open the driver video (not a video, or corrupt)")
        n = 0
        while max_frames is None or n < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            n += 1
            yield frame
        if n == 0:
            raise DriverError(f"{path}: the driver video has no frame OpenCV can decode (corrupt?)")
    finally:
        cap.release()


def video_fps(path) -> float:
    """Frame rate of a video file as OpenCV reads it (``DriverError`` if unreadable or not positive)."""
    cap = cv2.VideoCapture(str(path))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    finally:
        cap.release()
    if not (fps > 0 and np.isfinite(fps)):
        raise DriverError(f"{path}: cannot tell the driver video's frame rate")
    return fps


@dataclass(frozen=True, eq=False)
class DriverTrack:
    """The tracked performance of a whole driver video.

    Attributes
    ----------
    fps : float
        The driver's frame rate.
    ibug68 : ndarray of shape (F, 68, 2), float32
        Landmarks per frame, pixels; a frame where the face was lost repeats
        the last frame that had one.
    ear : ndarray of shape (F, 2)
        Eye aspect ratios (see :class:`TrackedFrame`).
    gaze : ndarray of shape (F, 2, 2)
        Dark-blob gaze per eye (see :class:`TrackedFrame`).
    found : ndarray of shape (F,), bool
        Whether the face was seen in each frame.
    size : (int, int)
        The driver's (W, H), pixels.
    iris : ndarray of shape (F, 2), optional
        The dark area showing in each eye (see :class:`TrackedFrame`);
        None: not measured (the blinks then come from the lids alone).
    mesh3d : ndarray of shape (F, K, 3), optional
        The stable mesh vertices with depth (see :class:`TrackedFrame`);
        None: not measured (no turn or nod is retargeted).
    """

    fps: float
    ibug68: np.ndarray
    ear: np.ndarray
    gaze: np.ndarray
    found: np.ndarray
    size: tuple[int, int]
    iris: np.ndarray | None = None
    mesh3d: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ibug68)


def track_frames(frames, fps: float, *, config: TrackerConfig | None = None, name: str = "the driver",
                 progress=None) -> DriverTrack:
    """Track every frame of an iterable of BGR frames.

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W, 3), uint8
    fps : float
        Their frame rate, Hz.
    config : TrackerConfig, optional
    name : str
        What to call the source in errors.
    progress : callable(int), optional
        Called with the number of frames tracked so far.

    Raises
    ------
    DriverError
        No frame, or no face in the first frame.
    """
    tr = Tracker(config)
    lm, ear, gaze, found, iris, mesh = [], [], [], [], [], []
    size = None
    for i, f in enumerate(frames):
        if size is None:
            size = (int(f.shape[1]), int(f.shape[0]))
        t = tr.step(f)
        if t is None:
            if i == 0:
                raise DriverError(f"{name}: no face in the first frame (the driver's neutral); "
                                  "start the video on a frontal face")
            lm.append(lm[-1])
            ear.append(ear[-1])
            gaze.append(gaze[-1])
            iris.append(iris[-1])
            mesh.append(mesh[-1])
            found.append(False)
        else:
            lm.append(t.ibug68)
            ear.append(t.ear)
            gaze.append(t.gaze)
            iris.append(t.iris)
            mesh.append(t.mesh3d)
            found.append(True)
        if progress is not None:
            progress(i + 1)
    if size is None:
        raise DriverError(f"{name}: no frames")
    return DriverTrack(fps=float(fps), ibug68=np.stack(lm).astype(np.float32), ear=np.stack(ear),
                       gaze=np.stack(gaze), found=np.array(found), size=size, iris=np.stack(iris),
                       mesh3d=np.stack(mesh).astype(np.float32))


def track_video(path, *, max_frames: int | None = None, config: TrackerConfig | None = None,
                progress=None) -> DriverTrack:
    """Track a driver video file (read with OpenCV); see :func:`track_frames`."""
    frames = read_video_frames(path, max_frames=max_frames)
    first = next(frames)  # DriverError for a missing or undecodable file
    fps = video_fps(path)

    def all_frames():
        yield first
        yield from frames

    return track_frames(all_frames(), fps, config=config, name=str(path), progress=progress)
