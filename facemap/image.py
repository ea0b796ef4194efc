"""Read photos of any common kind into one form: an (H, W, 3) uint8 BGR array.

JPEG, PNG, BMP, TIFF (and whatever else Pillow reads); grayscale, palette,
RGBA (composited on white), CMYK, 16-bit and float images; EXIF orientation
applied, so the array is the photo as a person sees it.

A plain JPEG (8-bit gray or YCbCr, complete, its orientation in at most one
EXIF block) is decoded by OpenCV, with the orientation read here: the same
pixels as Pillow's (the same libjpeg-turbo settings; ``tests/test_image.py``
holds every orientation and the corpus to it) in a fifth of the time, and
without importing Pillow, which a still otherwise pays for.  Every other file,
and any JPEG this reader is unsure of, goes to Pillow.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from .errors import ImageError

MIN_SIDE = 64
MAX_PIXELS = 80_000_000


def load_image(src: str | os.PathLike | np.ndarray) -> np.ndarray:
    """Load a photo as an (H, W, 3) uint8 BGR array (OpenCV's order).

    Parameters
    ----------
    src : path or ndarray
        A file path, or an array: (H, W) gray, (H, W, 3) BGR or (H, W, 4)
        BGRA, of dtype uint8, uint16 or float in [0, 1].

    Raises
    ------
    ImageError
        Missing file, not an image, corrupt data, unusable size or dtype.
    """
    if isinstance(src, np.ndarray):
        return _normalize_array(src, "image array")
    path = Path(src)
    if not path.exists():
        raise ImageError(f"{path}: no such file")
    if path.is_dir():
        raise ImageError(f"{path}: is a directory, not an image")
    arr = _read_plain_jpeg(path)
    if arr is not None:
        return _normalize_array(arr, str(path))
    from PIL import Image, ImageOps, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                if im.width * im.height > MAX_PIXELS:
                    raise ImageError(f"{path}: {im.width}x{im.height} is too large (limit {MAX_PIXELS} pixels)")
                im = ImageOps.exif_transpose(im)
                arr = _pil_to_bgr(im)
    except ImageError:
        raise
    except UnidentifiedImageError:
        raise ImageError(f"{path}: not an image file (JPEG, PNG, BMP or TIFF expected)") from None
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise ImageError(f"{path}: image is too large to decode safely") from None
    except (OSError, SyntaxError, ValueError) as e:
        raise ImageError(f"{path}: corrupt or truncated image ({e})") from None
    return _normalize_array(arr, str(path))


def _read_plain_jpeg(path: Path) -> np.ndarray | None:
    """A plain JPEG's (H, W, 3) uint8 BGR pixels, EXIF orientation applied; None for anything else.

    None also for a file that cannot be read or decoded here: Pillow then
    reads it and reports what is wrong, as for any other file.
    """
    try:
        data = path.read_bytes()
    except OSError:
        return None
    header = _plain_jpeg_header(data)
    if header is None:
        return None
    width, height, orientation = header
    if width * height > MAX_PIXELS:
        return None  # Pillow's path says which limit it passes
    import cv2

    # the orientation is applied below, from the same EXIF block Pillow would read
    a = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if a is None or a.shape != (height, width, 3):
        return None
    return np.ascontiguousarray(_ORIENT[orientation](a))


#: EXIF orientation -> the view of the stored array that shows the photo upright (what Pillow's
#: ``ImageOps.exif_transpose`` does for each)
_ORIENT = {
    1: lambda a: a,
    2: lambda a: a[:, ::-1],  # mirror left-right
    3: lambda a: a[::-1, ::-1],  # half turn
    4: lambda a: a[::-1],  # mirror top-bottom
    5: lambda a: a.transpose(1, 0, 2),  # transpose
    6: lambda a: a.transpose(1, 0, 2)[:, ::-1],  # quarter turn clockwise
    7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),  # transverse
    8: lambda a: a.transpose(1, 0, 2)[::-1],  # quarter turn counter-clockwise
}

_SOF = {0xC0, 0xC1, 0xC2}  # baseline, extended and progressive Huffman (8-bit)
_XMP = b"http://ns.adobe.com/xap/1.0/\x00"
_XMP_ORIENTATION = re.compile(rb'tiff:Orientation(="|>)([0-9])')  # Pillow's own pattern (Image.getexif)


def _plain_jpeg_header(data: bytes) -> tuple[int, int, int] | None:
    """(width, height, EXIF orientation) of a JPEG OpenCV decodes as Pillow does, else None.

    Plain: an 8-bit gray or 3-component frame (no CMYK, which the two convert
    differently, no Adobe RGB transform, no arithmetic coding), the file
    complete (ends with EOI: a truncated one goes to Pillow, which refuses
    it), and the orientation, if any, in one EXIF block's first directory or,
    without one there, in the XMP packet, where Pillow looks next.
    """
    n = len(data)
    if n < 4 or data[:3] != b"\xff\xd8\xff" or data[-2:] != b"\xff\xd9":
        return None
    i, exif, xmp, size = 2, None, None, None
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(data[i + 2:i + 4], "big")
        seg = data[i + 4:i + 2 + length]
        if length < 2 or len(seg) != length - 2:
            return None
        if marker == 0xDA:  # start of scan: the header is complete
            break
        if marker == 0xE1 and seg.startswith(b"Exif\x00\x00"):
            if exif is not None:
                return None  # Pillow joins several blocks
            exif = seg[6:]
        elif marker == 0xE1 and seg.startswith(_XMP):
            xmp = seg[len(_XMP):]  # Pillow keeps the last packet
        elif marker == 0xEE and seg.startswith(b"Adobe"):
            if len(seg) < 12 or seg[11] != 1:
                return None  # only the YCbCr transform, which both decoders apply alike

        elif 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if marker not in _SOF or size is not None or len(seg) < 6 or seg[0] != 8 or seg[5] not in (1, 3):
                return None
            size = (int.from_bytes(seg[3:5], "big"), int.from_bytes(seg[1:3], "big"))
        i += 2 + length
    else:
        return None
    if size is None or min(size) == 0:
        return None
    orientation = 0 if exif is None else _exif_orientation(exif)
    if orientation == 0 and xmp is not None:
        m = _XMP_ORIENTATION.search(xmp)
        orientation = (int(m[2]) if 1 <= int(m[2]) <= 8 else None) if m else 0
    if orientation is None:
        return None
    return size[0], size[1], orientation or 1


def _exif_orientation(tiff: bytes) -> int | None:
    """The orientation (1-8) in an EXIF block's first directory; 0 without one; None where unsure."""
    if len(tiff) < 8 or tiff[:4] not in (b"II*\x00", b"MM\x00*"):
        return None
    order = "little" if tiff[:2] == b"II" else "big"
    ifd = int.from_bytes(tiff[4:8], order)
    if ifd < 8 or ifd + 2 > len(tiff):
        return None
    count = int.from_bytes(tiff[ifd:ifd + 2], order)
    end = ifd + 2 + 12 * count
    if end > len(tiff):
        return None
    for e in range(ifd + 2, end, 12):
        if int.from_bytes(tiff[e:e + 2], order) != 0x0112:
            continue
        kind, num = int.from_bytes(tiff[e + 2:e + 4], order), int.from_bytes(tiff[e + 4:e + 8], order)
        value = int.from_bytes(tiff[e + 8:e + 10], order)
        return value if kind == 3 and num == 1 and 1 <= value <= 8 else None
    return 0


def _pil_to_bgr(im) -> np.ndarray:
    mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        a = np.asarray(im).astype(np.float64)
        if mode == "F":
            hi = 1.0 if a.max() <= 1.0 else 255.0
        else:
            hi = 65535.0 if a.max() > 255 else 255.0
        g = np.clip(a / hi * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return np.repeat(g[:, :, None], 3, axis=2)
    if mode in ("RGBA", "LA", "PA") or (mode == "P" and "transparency" in im.info):
        im = im.convert("RGBA")
        a = np.asarray(im).astype(np.float32)
        alpha = a[:, :, 3:4] / 255.0
        rgb = a[:, :, :3] * alpha + 255.0 * (1 - alpha)
        return np.ascontiguousarray(rgb[:, :, ::-1] + 0.5).astype(np.uint8)
    im = im.convert("RGB")
    return np.ascontiguousarray(np.asarray(im)[:, :, ::-1])


def _normalize_array(a: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4):
        raise ImageError(f"{what}: expected shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    h, w = a.shape[:2]
    if min(h, w) < MIN_SIDE:
        raise ImageError(f"{what}: {w}x{h} is too small (at least {MIN_SIDE} px a side)")
    if h * w > MAX_PIXELS:
        raise ImageError(f"{what}: {w}x{h} is too large (limit {MAX_PIXELS} pixels)")
    if a.dtype == np.uint8:
        pass
    elif a.dtype == np.uint16:
        a = (a.astype(np.uint32) * 255 + 32767) // 65535
        a = a.astype(np.uint8)
    elif np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            raise ImageError(f"{what}: contains NaN or infinite values")
        a = np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
    else:
        raise ImageError(f"{what}: unsupported dtype {a.dtype}")
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    elif a.shape[2] == 4:
        alpha = a[:, :, 3:4].astype(np.float32) / 255.0
        a = (a[:, :, :3].astype(np.float32) * alpha + 255.0 * (1 - alpha) + 0.5).astype(np.uint8)
    return np.ascontiguousarray(a)


def to_gray(bgr: np.ndarray) -> np.ndarray:
    """(H, W) uint8 luma of a BGR image."""
    import cv2

    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
