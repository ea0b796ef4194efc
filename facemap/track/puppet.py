"""Drive a fitted face with a tracked performance: the pieces ``facemap puppet`` is made of.

References
----------
Kartynnik et al. 2019 (Face Mesh tracking); Umeyama 1991 (head similarity);
Casiez, Roussel & Vogel, CHI 2012 (One Euro filter): see
:mod:`facemap.track.tracker` and :mod:`facemap.track.retarget`.
"""

from __future__ import annotations

import numpy as np

from .retarget import Calibration, RetargetConfig, calibrate, retarget
from .tracker import DriverTrack
from .trackfile import ControlFrames

__all__ = ["drive", "face_calibration"]


def face_calibration(photo_bgr: np.ndarray, fit, rig, *, context=None) -> Calibration:
    """How the tracker sees this face: :func:`facemap.track.retarget.calibrate` on its own renders.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    fit : facemap.fitfile.Fit
    rig : facemap.rig.Rig
        The rig of ``fit.wireframe``.
    context : render.context.GLContext, optional
        Draw with this context instead of making one.
    """
    import cv2

    from render.offscreen import OffscreenRenderer

    with OffscreenRenderer(photo_bgr, fit.wireframe, context=context) as r:
        return calibrate(rig, lambda nodes: cv2.cvtColor(r.render(nodes), cv2.COLOR_RGBA2BGR))


def drive(rig, driver: DriverTrack, *, config: RetargetConfig | None = None,
          calibration: Calibration | None = None) -> ControlFrames:
    """The control frames of a driver's performance on a rig, one per driver frame, at its fps.

    Raises
    ------
    facemap.track.DriverError
        The driver's fps is outside 1-120, or its neutral frame has no face.
    """
    from .tracker import DriverError

    if not 1 <= driver.fps <= 120:
        raise DriverError(f"the driver's frame rate {driver.fps:g} fps is outside 1-120")
    values = retarget(rig, driver, config, calibration=calibration)
    return ControlFrames(fps=driver.fps, values=values)
