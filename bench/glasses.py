"""Rigid glasses and brow-free blinks on every face we have: the corpus's stills and the six development faces.

One line per photo:

``glasses``  :func:`facemap.look.glasses.detect_glasses` finds a frame (``dark``: with dark lenses),
             with its bridge and lower rims' strengths (thresholds ``GlassesConfig``);
``frame``    largest travel (pixels) of the frame's nodes (the ``glasses`` group, less the lids and
             eyeballs behind clear lenses) at ``brow_raise=1, brow_frown=0.5`` (head still), before
             (``rigid_glasses=False``) -> now; glasses faces only;
``drag``     largest travel (pixels) of the brows' hair band at ``blink_l=blink_r=1``: the texture from
             each brow row down by 0.07 eye distances (12 x 5 points a brow, each carried by its rest
             triangle), before (``lid_row3_follow=0.6``, the old default) -> now;
``closed``   largest lid gap left at blink=1 (pixels; 0 is closed).

"Before" is this rig with the old behaviour's settings (the rig's code is otherwise unchanged:
``facemap render`` of every non-blink pose is byte-identical to the tree before this change).

Run: ``python bench/glasses.py [--only NAME[,NAME]]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from facemap.look.glasses import GROUP, detect_glasses, with_glasses  # noqa: E402
from facemap.mapping.fitting import fit  # noqa: E402
from facemap.rig import Rig, RigConfig, controls  # noqa: E402
from facemap.wireframe import SURROUND_REACH, retile_surround  # noqa: E402

HAIR = 0.07


def brow_drag(rig: Rig, posed: np.ndarray) -> float:
    """Largest travel (pixels) of the brows' hair band (see the module docstring)."""
    wf, fr = rig.wireframe, rig.frame
    p0 = rig.rest.astype(np.float64)
    tris = wf.triangles[np.concatenate([wf.layers["skin"], wf.layers["surround"]])]
    q = []
    for s in ("l", "r"):
        b = p0[wf.group(f"brow_{s}")]
        b = b[np.argsort(b @ fr.u)]
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(b, axis=0), axis=1))]
        t = np.linspace(0.0, arc[-1], 12)
        line = np.c_[np.interp(t, arc, b[:, 0]), np.interp(t, arc, b[:, 1])]
        q += [line + d * fr.scale * fr.v for d in np.linspace(0.005, HAIR, 5)]
    q = np.concatenate(q)
    a, v0, v1 = p0[tris[:, 0]], p0[tris[:, 1]] - p0[tris[:, 0]], p0[tris[:, 2]] - p0[tris[:, 0]]
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    d = q[:, None, :] - a[None]
    s_ = (d[..., 0] * v1[:, 1] - d[..., 1] * v1[:, 0]) / den
    t_ = (v0[:, 0] * d[..., 1] - v0[:, 1] * d[..., 0]) / den
    inside = (s_ >= -1e-9) & (t_ >= -1e-9) & (s_ + t_ <= 1 + 1e-9)
    worst = 0.0
    for i in np.flatnonzero(inside.any(axis=1)):
        k = int(np.flatnonzero(inside[i])[0])
        w = np.array([1 - s_[i, k] - t_[i, k], s_[i, k], t_[i, k]])
        worst = max(worst, float(np.linalg.norm(w @ posed[tris[k]].astype(np.float64) - q[i])))
    return worst


def faces(only: set[str] | None):
    from _corpus import corpus_dir
    from _faces import shared_faces

    for p in sorted(corpus_dir().glob("*.jpg")) + [corpus_dir() / "average.png"]:
        if not only or p.name in only:
            yield p.name, cv2.imread(str(p))
    for name, img, _ in shared_faces():
        if not only or name in only:
            yield name, img


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", help="comma-separated photo names")
    args = ap.parse_args()
    only = set(args.only.split(",")) if args.only else None
    old = RigConfig(rigid_glasses=False, lid_row3_follow=0.6)
    blink = controls(blink_l=1.0, blink_r=1.0)
    brows = controls(brow_raise=1.0, brow_frown=0.5)
    hits, drags = [], []
    print(f"{'photo':28s} {'glasses':>8s} {'bridge':>6s} {'rims':>9s} {'frame px':>12s} {'drag px':>12s} {'closed':>6s}")
    for name, img in faces(only):
        try:
            wf = retile_surround(fit(img).wireframe, img.shape[1], img.shape[0], reach=SURROUND_REACH)
        except Exception as e:  # noqa: BLE001 - a photo the fit refuses is reported, not fatal
            print(f"{name[:28]:28s} no fit: {type(e).__name__}")
            continue
        g = detect_glasses(img, wf)
        wg = with_glasses(img, wf)
        now, before = Rig(wg), Rig(wg, old)
        frame = "-"
        if GROUP in wg.groups:
            held = now._rigid
            mv = [float(np.abs(r.pose(brows)[held] - r.rest[held]).max()) for r in (before, now)]
            frame = f"{mv[0]:5.2f}->{mv[1]:4.2f}"
            hits.append(name)
        pn = now.pose(blink)
        dr = (brow_drag(before, before.pose(blink)), brow_drag(now, pn))
        drags.append(dr)
        gap = max(float(np.max((pn[wf.group(f"eye_{s}_lower_lid")[::-1][1:-1]]
                                - pn[wf.group(f"eye_{s}_upper_lid")[1:-1]]) @ now.frame.v)) for s in ("l", "r"))
        if GROUP in wg.groups and "glasses_opaque" in wg.groups:
            gap = float("nan")  # dark lenses: the lids do not close (nothing shows behind them)
        seen = ("dark" if g.opaque else "yes") if g.found else "-"
        print(f"{name[:28]:28s} {seen:>8s} {g.bridge:6.2f} {g.rim_l:4.2f}/{g.rim_r:4.2f} {frame:>12s} "
              f"{dr[0]:5.2f}->{dr[1]:4.2f} {gap:6.2f}", flush=True)
    d = np.array(drags)
    print(f"\nglasses on {len(hits)}: {', '.join(hits)}")
    print(f"brow-hair drag at blink=1, px: before median {np.median(d[:, 0]):.2f} max {d[:, 0].max():.2f}; "
          f"now median {np.median(d[:, 1]):.2f} max {d[:, 1].max():.2f} ({len(d)} faces)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
