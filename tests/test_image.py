import io

import cv2
import numpy as np
import pytest
from PIL import Image

from facemap.errors import ImageError
from facemap.image import load_image

from _faces import astronaut_bgr


@pytest.fixture(scope="module")
def photo():
    return astronaut_bgr()


def _save(tmp_path, name, pil, **kw):
    p = tmp_path / name
    pil.save(p, **kw)
    return p


@pytest.mark.parametrize("fmt", ["png", "bmp", "tiff", "jpeg"])
def test_formats_round_trip(tmp_path, photo, fmt):
    pil = Image.fromarray(photo[:, :, ::-1])
    p = _save(tmp_path, f"a.{fmt}", pil)
    out = load_image(p)
    assert out.shape == photo.shape and out.dtype == np.uint8
    tol = 6 if fmt == "jpeg" else 0
    assert np.abs(out.astype(int) - photo).mean() <= tol


def test_gray_rgba_16bit(tmp_path, photo):
    gray = cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)
    out = load_image(_save(tmp_path, "g.png", Image.fromarray(gray)))
    assert out.shape == photo.shape and np.array_equal(out[:, :, 0], gray)
    rgba = np.dstack([photo[:, :, ::-1], np.full(gray.shape, 255, np.uint8)])
    out = load_image(_save(tmp_path, "a.png", Image.fromarray(rgba, "RGBA")))
    assert np.array_equal(out, photo)
    g16 = gray.astype(np.uint16) * 257
    p = tmp_path / "g16.png"
    cv2.imwrite(str(p), g16)
    out = load_image(p)
    assert np.abs(out[:, :, 0].astype(int) - gray).max() <= 1
    # arrays too
    assert load_image(g16).dtype == np.uint8
    assert load_image(photo.astype(np.float32) / 255).shape == photo.shape


def test_exif_rotation_applied(tmp_path, photo):
    pil = Image.fromarray(photo[:, :, ::-1])
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to view"
    rotated = pil.transpose(Image.Transpose.ROTATE_90)  # stored sideways
    p = tmp_path / "exif.jpg"
    rotated.save(p, exif=exif.tobytes(), quality=95)
    out = load_image(p)
    assert out.shape == photo.shape
    assert np.abs(out.astype(int) - photo).mean() < 6


def test_bad_images(tmp_path):
    with pytest.raises(ImageError, match="no such file"):
        load_image(tmp_path / "missing.jpg")
    (tmp_path / "t.jpg").write_text("hello")
    with pytest.raises(ImageError, match="not an image"):
        load_image(tmp_path / "t.jpg")
    buf = io.BytesIO()
    Image.fromarray(np.zeros((200, 200, 3), np.uint8)).save(buf, "JPEG")
    (tmp_path / "cut.jpg").write_bytes(buf.getvalue()[: len(buf.getvalue()) // 3])
    with pytest.raises(ImageError, match="corrupt or truncated"):
        load_image(tmp_path / "cut.jpg")
    with pytest.raises(ImageError, match="too small"):
        load_image(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ImageError, match="expected shape"):
        load_image(np.zeros((100, 100, 2), np.uint8))
    with pytest.raises(ImageError, match="is a directory"):
        load_image(tmp_path)


# ---- the plain-JPEG reader (OpenCV, orientation read by facemap.image) against Pillow's own reading


def _pillow_bgr(path) -> np.ndarray:
    """The photo as Pillow shows it: EXIF orientation applied, BGR (what load_image gave before the fast reader)."""
    from PIL import ImageOps

    with Image.open(path) as im:
        return np.ascontiguousarray(np.asarray(ImageOps.exif_transpose(im).convert("RGB"))[:, :, ::-1])


def _noise(h=90, w=130, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("mode", ["RGB", "L"])
def test_plain_jpeg_every_orientation_as_pillow_reads_it(tmp_path, orientation, mode):
    """Each EXIF orientation gives Pillow's pixels exactly, and through the fast reader (not Pillow's path)."""
    from facemap.image import _read_plain_jpeg

    rgb = _noise()
    im = Image.fromarray(rgb if mode == "RGB" else rgb[:, :, 0])
    exif = Image.Exif()
    exif[0x0112] = orientation
    p = tmp_path / "o.jpg"
    im.save(p, exif=exif.tobytes(), quality=90)
    want = _pillow_bgr(p)
    assert want.shape[:2] == ((90, 130) if orientation <= 4 else (130, 90))
    assert _read_plain_jpeg(p) is not None
    out = load_image(p)
    assert out.shape == want.shape and np.array_equal(out, want)


_XMP = b'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF><rdf:Description tiff:Orientation="%d"/></rdf:RDF></x:xmpmeta>'


@pytest.mark.parametrize("kind", ["progressive", "big-endian exif", "no exif", "4:2:0", "xmp and exif",
                                  "xmp orientation only"])
def test_plain_jpeg_variants(tmp_path, kind):
    from facemap.image import _read_plain_jpeg

    im = Image.fromarray(_noise(77, 101, seed=1)[:, :, ::-1])
    p = tmp_path / "v.jpg"
    exif = Image.Exif()
    exif[0x0112] = 8
    kw: dict = {"quality": 85}
    if kind == "progressive":
        kw.update(progressive=True, exif=exif.tobytes())
    elif kind == "big-endian exif":
        exif.endian = ">"
        kw.update(exif=exif.tobytes())
        assert kw["exif"][6:8] == b"MM"
    elif kind == "4:2:0":
        kw.update(subsampling=2, exif=exif.tobytes())
    elif kind == "xmp and exif":  # EXIF's orientation wins in Pillow
        kw.update(exif=exif.tobytes(), xmp=_XMP % 3)
    elif kind == "xmp orientation only":  # without EXIF's, Pillow takes the XMP packet's
        kw.update(xmp=_XMP % 6)
    im.save(p, **kw)
    want = _pillow_bgr(p)
    assert want.shape[:2] == ((77, 101) if kind == "no exif" else (101, 77))
    assert _read_plain_jpeg(p) is not None
    assert np.array_equal(load_image(p), want)


@pytest.mark.parametrize("kind", ["cmyk", "two exif blocks", "trailing bytes", "truncated", "odd orientation",
                                  "odd xmp orientation", "adobe rgb"])
def test_other_jpegs_go_to_pillow(tmp_path, kind):
    """JPEGs the fast reader is unsure of are Pillow's: the same pixels (or the same error) as before."""
    from facemap.image import _read_plain_jpeg

    rgb = _noise(80, 96, seed=2)
    p = tmp_path / "x.jpg"
    buf = io.BytesIO()
    exif = Image.Exif()
    exif[0x0112] = 6
    if kind == "cmyk":
        Image.fromarray(rgb).convert("CMYK").save(buf, "JPEG")
    elif kind == "odd xmp orientation":
        Image.fromarray(rgb).save(buf, "JPEG", xmp=_XMP % 9)
    elif kind == "adobe rgb":  # an Adobe block saying the 3 components are RGB (transform 0), after SOI
        Image.fromarray(rgb).save(buf, "JPEG")
        data = buf.getvalue()
        buf = io.BytesIO(data[:2] + b"\xff\xee\x00\x0eAdobe\x00\x64\x00\x00\x00\x00\x00" + data[2:])
    elif kind == "odd orientation":
        exif[0x0112] = 9
        Image.fromarray(rgb).save(buf, "JPEG", exif=exif.tobytes())
    else:
        Image.fromarray(rgb).save(buf, "JPEG", exif=exif.tobytes())
    data = buf.getvalue()
    if kind == "two exif blocks":  # a second APP1 Exif block right after the first (Pillow joins them)
        at = data.index(b"\xff\xe1")
        seg = data[at:at + 2 + int.from_bytes(data[at + 2:at + 4], "big")]
        data = data[:at] + seg + seg + data[at + len(seg):]
    elif kind == "trailing bytes":
        data += b"camera notes"
    elif kind == "truncated":
        data = data[: len(data) // 2]
    p.write_bytes(data)
    assert _read_plain_jpeg(p) is None
    if kind == "truncated":
        with pytest.raises(ImageError, match="corrupt or truncated"):
            load_image(p)
        return
    assert np.array_equal(load_image(p), _pillow_bgr(p))


def test_corpus_jpegs_read_as_pillow_reads_them():
    """Every JPEG of the face corpus: the fast reader's pixels are Pillow's."""
    from facemap.image import _read_plain_jpeg

    from _corpus import corpus_stills

    jpegs = [p for p in corpus_stills() if p.suffix.lower() == ".jpg"]
    assert len(jpegs) >= 30
    for p in jpegs:
        fast = _read_plain_jpeg(p)
        assert fast is not None, p.name
        assert np.array_equal(fast, _pillow_bgr(p)), p.name
