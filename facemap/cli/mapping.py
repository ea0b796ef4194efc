"""CLI commands of the mapping core: ``facemap fit`` and ``facemap composite``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import FacemapError
from .args import add_face_option


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help="fit the face wireframe to a photo",
                       description="Fit the DECface-style wireframe to the largest face in PHOTO (or the one "
                                   "--face names); a face at any roll, or upside down, is fitted the right way up.")
    p.add_argument("photo", help="JPEG, PNG, BMP or TIFF photo of a frontal face")
    p.add_argument("-o", "--output", required=True, help="fit.json to write")
    p.add_argument("--overlay", help="also write the photo with the wireframe drawn on it (PNG/JPEG)")
    p.add_argument("--detector", choices=("mesh", "classic"), default="mesh",
                   help="feature detector (default: mesh; falls back to classic if its models are missing)")
    p.add_argument("--init", choices=("affine", "landmarks"), default=None,
                   help="initial placement (default: landmarks when the detector gives them, else affine)")
    p.add_argument("--no-register", action="store_true", help="skip the spline-based registration")
    p.add_argument("--reference", help="composite reference directory (default: the bundled one)")
    add_face_option(p)
    p.set_defaults(func=_cmd_fit)

    q = sub.add_parser("faces", help="list the faces found in a photo (for --face N)",
                       description="List each face found in PHOTO: its number for --face (0 is the largest, "
                                   "then by size), box, outer-eye-corner distance and detector confidence.")
    q.add_argument("photo", help="JPEG, PNG, BMP or TIFF photo")
    q.add_argument("-o", "--output", help="also write the photo with each face's box and number drawn on it")
    q.set_defaults(func=_cmd_faces)

    c = sub.add_parser("composite", help="build a composite reference face from several photos",
                       description="Align photos' features, warp each to the mean shape through the wireframe, "
                                   "average; writes face.png, face.json (reference wireframe) and sources.json.")
    c.add_argument("images", nargs="+", help="photos of frontal faces")
    c.add_argument("-o", "--output", required=True, help="directory to write")
    c.add_argument("--no-mirror", action="store_true", help="do not add mirrored copies")
    c.add_argument("--detector", choices=("mesh", "classic"), default="mesh")
    c.set_defaults(func=_cmd_composite)


def _cmd_fit(args: argparse.Namespace) -> int:
    import cv2

    from ..mapping.fitting import fit, load_reference
    from ..store.fitfile import save_fit
    from ..files import write_atomic
    from ..image import load_image
    from ..overlay import draw_overlay

    from ..errors import FeatureError, NoFaceFound

    from ..store.fitcache import photo_digest, with_source

    if args.overlay and not cv2.haveImageWriter(args.overlay):  # before the fit: refused at once
        raise FacemapError(f"{args.overlay}: cannot write an overlay image of type "
                           f"{Path(args.overlay).suffix or 'none'!r}; name it .png or .jpg")
    img = load_image(args.photo)
    digest = photo_digest(args.photo)
    ref = load_reference(args.reference) if args.reference else None
    try:
        f = fit(img, detector=args.detector, init=args.init, register=not args.no_register, face=args.face) \
            if ref is None else fit(img, reference=ref, detector=args.detector, init=args.init,
                                    register=not args.no_register, face=args.face)
    except (NoFaceFound, FeatureError) as e:
        raise type(e)(f"{args.photo}: {e}") from None
    for note in f.notes:
        print(f"facemap: note: {note}", file=sys.stderr)
    f = with_source(f, digest, face=args.face)  # so that a fit.json beside the photo is known to belong to it
    overlay = None
    if args.overlay:
        ext = Path(args.overlay).suffix.lower() or ".png"
        ok, buf = cv2.imencode(ext, draw_overlay(img, f.wireframe))
        if not ok:
            raise FacemapError(f"{args.overlay}: cannot encode an image of type {ext}")
        overlay = buf
    save_fit(f, args.output)
    if overlay is not None:
        write_atomic(args.overlay, overlay.tobytes())
    t = f.timings_ms
    print(f"fitted {f.wireframe.n_nodes} nodes ({f.detector}, {f.init}"
          f"{', registered' if f.registered else ''}) in {t['total']:.0f} ms -> {args.output}")
    return 0


def _cmd_faces(args: argparse.Namespace) -> int:
    import cv2

    from ..image import load_image
    from ..mapping.detect_mesh import find_faces

    img = load_image(args.photo)
    faces = find_faces(img, recrop=False)
    if args.output:
        from ..files import write_atomic

        ext = Path(args.output).suffix.lower() or ".png"
        ok, buf = cv2.imencode(ext, draw_numbered_boxes(img, [r.face_box for r in faces]))
        if not ok:
            raise FacemapError(f"{args.output}: cannot encode an image of type {ext}")
    print(f"{args.photo}: {len(faces)} face{'' if len(faces) == 1 else 's'}")
    for r in faces:
        x, y, w, h = r.face_box
        eyes = float(np.linalg.norm(r.ibug68[45].astype(float) - r.ibug68[36]))
        print(f"  {r.index}: box {x:.0f},{y:.0f} {w:.0f}x{h:.0f}  eyes {eyes:.0f} px apart  "
              f"confidence {r.detector_score:.2f}")
    if args.output:
        write_atomic(args.output, buf.tobytes())
        print(f"wrote {args.output}")
    return 0


def draw_numbered_boxes(image: np.ndarray, boxes) -> np.ndarray:
    """A copy of `image` (H, W, 3) uint8 BGR with each ``(x, y, w, h)`` box (pixels) outlined and numbered from 0."""
    import cv2

    out = image.copy()
    scale = max(0.5, max(image.shape[:2]) / 800)
    thick = max(1, round(2 * scale))
    for i, (x, y, w, h) in enumerate(boxes):
        p0, p1 = (round(x), round(y)), (round(x + w), round(y + h))
        cv2.rectangle(out, p0, p1, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.rectangle(out, p0, p1, (0, 255, 255), thick, cv2.LINE_AA)
        org = (p0[0] + thick + 2, p0[1] + int(30 * scale))
        cv2.putText(out, str(i), org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick + 3, cv2.LINE_AA)
        cv2.putText(out, str(i), org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 255, 255), thick, cv2.LINE_AA)
    return out


def _cmd_composite(args: argparse.Namespace) -> int:
    from ..mapping.composite import build_composite, save_composite

    c = build_composite(args.images, names=args.images, mirror=not args.no_mirror, detector=args.detector)
    save_composite(c, args.output)
    print(f"composite of {len(c.sources)} faces -> {args.output}")
    return 0
