"""Whole frames drawn and read back through their dirty rectangles only.

>>> with OffscreenRenderer(photo, wf, size=(1280, 720)) as r:
...     frames = DamagedFrames(r, pixel_format="yuv420p")
...     for nodes in poses:
...         f = frames.render(nodes)     # (1080, 1280) uint8 I420, equal to converting a full render

Each frame starts from the rest frame (rendered once) and only the rectangle
:class:`render.dirty.Damage` gives is drawn (scissored), read back and
pasted in; the result equals a full :meth:`OffscreenRenderer.render` pixel
for pixel (``tests/test_dirty.py``).  Frames come from a small ring of
buffers, so a consumer on another thread (the encoder's writer) may hold a
frame while the next ones are drawn: a buffer is reused ``buffers`` frames
later.

``pixel_format="yuv420p"`` hands out planar 4:2:0 frames (OpenCV's BT.601
I420, the layout ffmpeg's ``yuv420p`` reads), converted only inside the dirty
rectangle, grown to even coordinates so no chroma block is split: the
conversion of the whole frame is then never done, and the encoder's pipe
carries 1.5 bytes a pixel instead of 4.
"""

from __future__ import annotations

from typing import Iterable, Iterator

import cv2
import numpy as np

from .dirty import Damage

__all__ = ["DamagedFrames", "PIXEL_FORMATS", "rgba_to_yuv420p"]

PIXEL_FORMATS = ("rgba", "yuv420p")


def rgba_to_yuv420p(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 RGBA -> (H * 3 / 2, W) uint8 I420 (BT.601, limited range); H, W even."""
    return cv2.cvtColor(rgba, cv2.COLOR_RGBA2YUV_I420)


def _planes(i420: np.ndarray, w: int, h: int):
    """Y (h, w), U and V (h/2, w/2) views of an I420 buffer."""
    flat = i420.reshape(-1)
    y = flat[:w * h].reshape(h, w)
    q = (w // 2) * (h // 2)
    u = flat[w * h:w * h + q].reshape(h // 2, w // 2)
    v = flat[w * h + q:w * h + 2 * q].reshape(h // 2, w // 2)
    return y, u, v


def _outside(a, b) -> list[tuple[int, int, int, int]]:
    """Rectangle ``a`` (x, y, w, h) less rectangle ``b`` (or None), as at most four rectangles.

    Even coordinates in, even out: the parts keep 4:2:0 chroma blocks whole.
    """
    if b is None:
        return [a]
    ax0, ay0, ax1, ay1 = a[0], a[1], a[0] + a[2], a[1] + a[3]
    bx0, by0, bx1, by1 = max(b[0], ax0), max(b[1], ay0), min(b[0] + b[2], ax1), min(b[1] + b[3], ay1)
    if bx0 >= bx1 or by0 >= by1:
        return [a]
    parts = [(ax0, ay0, ax1 - ax0, by0 - ay0), (ax0, by1, ax1 - ax0, ay1 - by1),  # above, below
             (ax0, by0, bx0 - ax0, by1 - by0), (bx1, by0, ax1 - bx1, by1 - by0)]  # left, right
    return [p for p in parts if p[2] > 0 and p[3] > 0]


class DamagedFrames:
    """Full frames of an offscreen renderer, each drawn and read back in its dirty rectangle.

    Parameters
    ----------
    offscreen : render.offscreen.OffscreenRenderer
        Draws the frames (without overlay); its target is reused.
    pixel_format : {"rgba", "yuv420p"}
        Frames as (H, W, 4) RGBA or (H * 3 / 2, W) I420 (even H and W).
    buffers : int
        Frames handed out before a buffer is reused (at least 1).

    Attributes
    ----------
    rest : ndarray
        The rest frame, in ``pixel_format``.
    pixels_drawn : int
        Pixels drawn and read back so far (the dirty rectangles' areas).
    frames : int
        Frames rendered so far.
    """

    def __init__(self, offscreen, *, pixel_format: str = "rgba", buffers: int = 4) -> None:
        if pixel_format not in PIXEL_FORMATS:
            raise ValueError(f"pixel_format must be one of {PIXEL_FORMATS}, got {pixel_format!r}")
        if buffers < 1:
            raise ValueError(f"buffers must be at least 1, got {buffers}")
        w, h = offscreen.size
        yuv = pixel_format == "yuv420p"
        if yuv and (w % 2 or h % 2):
            raise ValueError(f"yuv420p needs an even width and height, got {w}x{h}")
        self._r = offscreen
        self.size = (w, h)
        self.pixel_format = pixel_format
        self.damage = Damage(offscreen.renderer, (w, h), even=yuv)
        rest_rgba = offscreen.render(offscreen.rest.copy()).copy()
        self.rest = rgba_to_yuv420p(rest_rgba) if yuv else rest_rgba
        self._bufs = [self.rest.copy() for _ in range(buffers)]
        self._dirty: list[tuple[int, int, int, int] | None] = [None] * buffers
        self._next = 0
        self.pixels_drawn = 0
        self.frames = 0

    def _views(self, frame: np.ndarray, rect) -> list[np.ndarray]:
        """Views of ``rect`` (x, y, w, h) in a whole frame: the RGBA block, or the Y, U, V blocks."""
        x, y, w, h = rect
        if self.pixel_format == "rgba":
            return [frame[y:y + h, x:x + w]]
        py, pu, pv = _planes(frame, *self.size)
        half = (slice(y // 2, (y + h) // 2), slice(x // 2, (x + w) // 2))
        return [py[y:y + h, x:x + w], pu[half], pv[half]]

    def _paste(self, dst: np.ndarray, region: np.ndarray, rect) -> None:
        """Put ``region`` (the rectangle's own pixels, in this format) into the frame ``dst``."""
        parts = [region] if self.pixel_format == "rgba" else _planes(region, rect[2], rect[3])
        for d, s in zip(self._views(dst, rect), parts):
            d[...] = s

    def _restore(self, dst: np.ndarray, rect) -> None:
        """Put the rest frame back into ``rect`` of ``dst``."""
        for d, s in zip(self._views(dst, rect), self._views(self.rest, rect)):
            d[...] = s

    def render(self, nodes: np.ndarray) -> np.ndarray:
        """The frame posed at ``nodes`` (N, 2): a ring buffer, valid for ``buffers`` frames."""
        rect = self.damage.rect(nodes)
        self._draw(nodes, rect)
        return self._finish(rect, self._read(rect))

    def render_many(self, poses: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
        """The frames of ``poses`` (each (N, 2)) in order, the same as :meth:`render` gives one by one.

        Each frame is drawn and handed to the GL (:meth:`OffscreenRenderer.flush`)
        before the work around it is done: the next frame's dirty rectangle
        while this one rasterises, then the next frame is drawn and flushed
        before this one is converted, pasted and handed out.  With a
        rasteriser thread (``LP_NUM_THREADS=1``) that work overlaps the
        rasterising; without one it is the same work as :meth:`render`'s, in
        the same order of frames.  A frame handed out is valid for
        ``buffers`` frames, as :meth:`render`'s.
        """
        it = iter(poses)
        nodes = next(it, None)
        if nodes is None:
            return
        rect = self.damage.rect(nodes)
        self._draw(nodes, rect)
        for following in it:
            after = self.damage.rect(following)  # while this frame rasterises
            region = self._read(rect)
            self._draw(following, after)  # the next one rasterises while this one is pasted and encoded
            yield self._finish(rect, region)
            rect = after
        yield self._finish(rect, self._read(rect))

    def _draw(self, nodes: np.ndarray, rect) -> None:
        if rect is not None:
            self._r.draw(nodes, rect=rect)
            self._r.flush()

    def _read(self, rect) -> np.ndarray | None:
        """The drawn rectangle in this format (a new array), or None for a frame at rest."""
        if rect is None:
            return None
        region = self._r.read(rect=rect)
        return rgba_to_yuv420p(region) if self.pixel_format == "yuv420p" else region

    def _finish(self, rect, region: np.ndarray | None) -> np.ndarray:
        """The next ring buffer made into the frame whose dirty ``rect`` holds ``region``."""
        i = self._next
        self._next = (i + 1) % len(self._bufs)
        buf = self._bufs[i]
        old = self._dirty[i]
        if old is not None:  # this buffer still holds an older frame's pixels there
            for part in _outside(old, rect):  # what this frame's rectangle will not overwrite anyway
                self._restore(buf, part)
        if rect is not None and region is not None:
            self._paste(buf, region, rect)
            self.pixels_drawn += rect[2] * rect[3]
        self._dirty[i] = rect
        self.frames += 1
        return buf
