"""CLI commands of the mapping core: ``facemap fit`` and ``facemap composite``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import FacemapError


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help="fit the face wireframe to a photo",
                       description="Fit the DECface-style wireframe to the largest frontal face in PHOTO.")
    p.add_argument("photo", help="JPEG, PNG, BMP or TIFF photo of a frontal face")
    p.add_argument("-o", "--output", required=True, help="fit.json to write")
    p.add_argument("--overlay", help="also write the photo with the wireframe drawn on it (PNG/JPEG)")
    p.add_argument("--detector", choices=("mesh", "classic"), default="mesh",
                   help="feature detector (default: mesh; falls back to classic if its models are missing)")
    p.add_argument("--init", choices=("affine", "landmarks"), default=None,
                   help="initial placement (default: landmarks when the detector gives them, else affine)")
    p.add_argument("--no-register", action="store_true", help="skip the spline-based registration")
    p.add_argument("--reference", help="composite reference directory (default: the bundled one)")
    p.set_defaults(func=_cmd_fit)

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
    from ..fitfile import save_fit
    from ..files import write_atomic
    from ..image import load_image
    from ..overlay import draw_overlay

    from ..errors import FeatureError, NoFaceFound

    from ..fitcache import photo_digest, with_source

    if args.overlay and not cv2.haveImageWriter(args.overlay):  # before the fit: refused at once
        raise FacemapError(f"{args.overlay}: cannot write an overlay image of type "
                           f"{Path(args.overlay).suffix or 'none'!r}; name it .png or .jpg")
    img = load_image(args.photo)
    digest = photo_digest(args.photo)
    ref = load_reference(args.reference) if args.reference else None
    try:
        f = fit(img, detector=args.detector, init=args.init, register=not args.no_register) if ref is None else \
            fit(img, reference=ref, detector=args.detector, init=args.init, register=not args.no_register)
    except (NoFaceFound, FeatureError) as e:
        raise type(e)(f"{args.photo}: {e}") from None
    for note in f.notes:
        print(f"facemap: note: {note}", file=sys.stderr)
    f = with_source(f, digest)  # so that a fit.json beside the photo is known to belong to it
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


def _cmd_composite(args: argparse.Namespace) -> int:
    from ..mapping.composite import build_composite, save_composite

    c = build_composite(args.images, names=args.images, mirror=not args.no_mirror, detector=args.detector)
    save_composite(c, args.output)
    print(f"composite of {len(c.sources)} faces -> {args.output}")
    return 0
